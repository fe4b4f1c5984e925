//! SIGINT, SIGTERM and SIGHUP become a cooperative stop: a flag the event
//! loop checks. (SIGHUP's default action would end the process at once,
//! leaving a run's shared memory behind when its terminal closes.)

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Once;

static STOP: AtomicBool = AtomicBool::new(false);
static INSTALL: Once = Once::new();

extern "C" fn on_signal(sig: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
    if sig == libc::SIGHUP {
        // The terminal is gone: what is still written to it would fail (and
        // a failed `eprintln!` panics), so standard streams that were the
        // terminal go to /dev/null. open, isatty, dup2 and close are
        // async-signal-safe.
        // SAFETY: only async-signal-safe calls on a NUL-terminated literal.
        unsafe {
            let null = libc::open(c"/dev/null".as_ptr(), libc::O_RDWR);
            if null >= 0 {
                for fd in 0..=2 {
                    if libc::isatty(fd) == 1 {
                        libc::dup2(null, fd);
                    }
                }
                if null > 2 {
                    libc::close(null);
                }
            }
        }
    }
}

/// Route SIGINT, SIGTERM and SIGHUP to [`stop_requested`] (idempotent).
pub fn install_stop_handlers() {
    INSTALL.call_once(|| unsafe {
        let mut action: libc::sigaction = std::mem::zeroed();
        action.sa_sigaction = on_signal as *const () as usize;
        libc::sigemptyset(&mut action.sa_mask);
        action.sa_flags = libc::SA_RESTART;
        libc::sigaction(libc::SIGINT, &action, std::ptr::null_mut());
        libc::sigaction(libc::SIGTERM, &action, std::ptr::null_mut());
        libc::sigaction(libc::SIGHUP, &action, std::ptr::null_mut());
    });
}

pub fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// Request a stop from inside the process (tests, in-process runs).
pub fn request_stop() {
    STOP.store(true, Ordering::SeqCst);
}

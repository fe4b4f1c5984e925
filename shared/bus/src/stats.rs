use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Mutex;
use std::time::Duration;

/// The stage counter that means "input was lost" (counts toward exit code 3).
pub const DATA_LOSS_COUNTER: &str = "data_loss";

/// Counters of one port.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PortStats {
    /// Service (edge) names the port used.
    pub services: Vec<String>,
    pub batches: u64,
    pub items: u64,
    /// Order-independent combination (wrapping sum) of batch checksums, so a
    /// sender's and a receiver's totals can be compared across fan-in.
    pub checksum: u64,
    /// Batches lost (sequence gaps) or dropped by an explicit option.
    pub dropped: u64,
    /// A live input's frames that it never saw (opened late, or full when
    /// they came): missed by design, so not lost.
    #[serde(default)]
    pub skipped: u64,
    /// Time spent blocked on a full subscriber (outputs) or waiting (inputs).
    pub blocked_ns: u64,
}

/// What a node reports at exit.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct NodeStats {
    pub instance_id: String,
    pub wall_ns: u64,
    pub cpu_ns: u64,
    /// Peak resident memory of the node's process, KiB (in process: of the
    /// whole process all nodes share).
    #[serde(default)]
    pub max_rss_kib: u64,
    pub inputs: BTreeMap<String, PortStats>,
    pub outputs: BTreeMap<String, PortStats>,
    pub counters: BTreeMap<String, u64>,
    pub notes: BTreeMap<String, String>,
}

impl NodeStats {
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        whole_file::write(
            path,
            &serde_json::to_vec_pretty(self).expect("stats serialise"),
        )
        .map_err(|e| e.error)
    }

    pub fn read(path: &Path) -> std::io::Result<NodeStats> {
        let bytes = std::fs::read(path)?;
        serde_json::from_slice(&bytes)
            .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidData, e))
    }

    /// Batches dropped on any port, plus input a stage could not read
    /// (e.g. the tail of a truncated recording).
    pub fn dropped(&self) -> u64 {
        self.inputs
            .values()
            .chain(self.outputs.values())
            .map(|p| p.dropped)
            .sum::<u64>()
            + self.counters.get(DATA_LOSS_COUNTER).copied().unwrap_or(0)
    }
}

#[derive(Default)]
pub(crate) struct StatsRegistry {
    inner: Mutex<NodeStats>,
}

impl StatsRegistry {
    pub(crate) fn update_port(&self, input: bool, port: &str, f: impl FnOnce(&mut PortStats)) {
        let mut s = self.inner.lock().unwrap();
        let map = if input { &mut s.inputs } else { &mut s.outputs };
        f(map.entry(port.to_string()).or_default());
    }

    pub(crate) fn count(&self, name: &str, by: u64) {
        *self
            .inner
            .lock()
            .unwrap()
            .counters
            .entry(name.to_string())
            .or_default() += by;
    }

    pub(crate) fn note(&self, name: &str, value: String) {
        self.inner
            .lock()
            .unwrap()
            .notes
            .insert(name.to_string(), value);
    }

    pub(crate) fn snapshot(&self, id: &str, wall: Duration, cpu: Duration) -> NodeStats {
        let mut s = self.inner.lock().unwrap().clone();
        s.instance_id = id.to_string();
        s.wall_ns = wall.as_nanos() as u64;
        s.cpu_ns = cpu.as_nanos() as u64;
        s.max_rss_kib = max_rss_kib();
        s
    }
}

/// CPU time of this thread (in-process nodes are threads) .
pub(crate) fn cpu_time() -> Duration {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: plain syscall into a stack value.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
}

/// Peak resident set size of this process, KiB.
pub(crate) fn max_rss_kib() -> u64 {
    // SAFETY: plain syscall filling a zeroed stack value.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) } != 0 {
        return 0;
    }
    ru.ru_maxrss.max(0) as u64
}

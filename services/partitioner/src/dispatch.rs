//! Who holds which partition, and when a worker has held one too long.
//!
//! A worker answers its partitions in the order it got them, so the oldest
//! unanswered one is the one it is working on. That partition started when
//! it was sent or when the worker last answered, whichever is later. If it
//! is not answered within its deadline (the slowest time per segment seen so
//! far, times a generous factor, never below a floor), the worker is
//! *suspect*: everything it holds is handed to the other workers, and it gets
//! nothing new. The first answer of a partition wins; the same partition gives
//! the same labels on any worker, so a late answer is only counted. A suspect
//! that answers again is trusted again; one that stays silent for a second
//! deadline is reported as stalled (the launcher kills it and its restart
//! policy brings it back). A worker that never greets is never given work,
//! and is reported once it is far behind the first worker that did.

use std::collections::{HashSet, VecDeque};
use std::time::{Duration, Instant};

use wire::{FeatureRecord, PartitionHeader};

/// A partition ready to go out: its name, records and header.
pub type Queued = (u64, Vec<FeatureRecord>, PartitionHeader);

/// How long a worker may take before its partitions go to another.
#[derive(Debug, Clone, Copy)]
pub struct Deadlines {
    /// No deadline is shorter.
    pub floor: Duration,
    /// Times the mean time per segment measured so far; and never less
    /// than this factor over 4 times the slowest partition so far (sizes
    /// differ, and so does the solve's cost per segment).
    pub factor: f64,
    /// Before any partition has been answered: no measurement yet.
    pub first: Duration,
    /// A worker that has not greeted this long after the first one did is stalled.
    pub greeting: Duration,
    /// A suspect is reported as stalled only after this long without a
    /// word (and a second deadline): handing a partition to another worker
    /// costs little, a restart costs more.
    pub stall: Duration,
}

impl Default for Deadlines {
    fn default() -> Self {
        Deadlines {
            floor: Duration::from_millis(500),
            factor: 8.0,
            first: Duration::from_secs(20),
            greeting: Duration::from_secs(10),
            stall: Duration::from_millis(1500),
        }
    }
}

struct InFlight {
    queued: Queued,
    sent_at: Instant,
}

impl InFlight {
    fn id(&self) -> u64 {
        self.queued.0
    }
    fn segments(&self) -> u64 {
        let h = &self.queued.2;
        u64::from(h.core_segments) + u64::from(h.halo_segments)
    }
}

#[derive(Default)]
struct Worker {
    /// Unanswered partitions, in the order they were sent.
    in_flight: VecDeque<InFlight>,
    /// The process id of the incarnation that greeted last.
    incarnation: Option<u32>,
    /// Its last greeting or answer.
    last_progress: Option<Instant>,
    /// Past a deadline without an answer since then.
    suspect_since: Option<Instant>,
    /// Reported as stalled (the incarnation reported).
    reported: bool,
    /// A slot with no worker behind it now (`ack_flag::AWAY`): given nothing.
    away: bool,
    /// Reached through the run's gateway (`ack_flag::REMOTE`): the launcher
    /// cannot restart it, so it is never reported as stalled.
    remote: bool,
}

/// What a greeting means.
#[derive(Debug, PartialEq, Eq)]
pub enum Greeting {
    /// The worker's first greeting.
    First,
    /// The same incarnation again.
    Again,
    /// A new incarnation: what the old one held is lost with it.
    Restarted,
}

/// What an answer means.
#[derive(Debug, PartialEq, Eq)]
pub enum Answer {
    /// The first answer of a partition in flight.
    First,
    /// A partition already answered (by another worker after a deadline).
    Late,
    /// A partition this dispatcher never sent (or forgot with an older plan).
    Unknown,
}

/// A worker to report as stalled.
#[derive(Debug, PartialEq, Eq)]
pub struct Stalled {
    pub worker: usize,
    /// Its process id, if it ever greeted.
    pub pid: Option<u32>,
    pub silent_for: Duration,
}

/// How many unanswered partitions a worker may hold. A remote worker's
/// answers come back through the gateway and the network: with a local
/// worker's window it would wait out that round trip after every partition.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Windows {
    pub local: usize,
    pub remote: usize,
}

/// Unanswered partitions per worker, and the deadlines that watch them.
pub struct Dispatcher {
    workers: Vec<Worker>,
    deadlines: Deadlines,
    /// Seconds and segments of the first answers so far (their ratio is the
    /// mean time per segment), and the slowest answer's seconds.
    measured: Option<(f64, u64, f64)>,
    /// Names of answered partitions (pruned to the latest plan's).
    answered: HashSet<u64>,
    first_greeting: Option<Instant>,
    pub late_answers: u64,
    pub deadline_redispatched: u64,
    pub stalled_reported: u64,
}

impl Dispatcher {
    pub fn new(workers: usize, deadlines: Deadlines) -> Dispatcher {
        Dispatcher {
            workers: (0..workers).map(|_| Worker::default()).collect(),
            deadlines,
            measured: None,
            answered: HashSet::new(),
            first_greeting: None,
            late_answers: 0,
            deadline_redispatched: 0,
            stalled_reported: 0,
        }
    }

    pub fn workers(&self) -> usize {
        self.workers.len()
    }

    /// Worker `w` (process `pid`) greets. On a restart, the partitions its
    /// old incarnation held that no other worker holds are returned, oldest
    /// first, to be sent again.
    pub fn greet(&mut self, w: usize, pid: u32, now: Instant) -> (Greeting, Vec<Queued>) {
        self.greet_with(w, pid, 0, now)
    }

    /// [`Dispatcher::greet`], with the greeting's [`wire::ack_flag`]s: an
    /// away slot is healthy and gets nothing; a remote worker's silence
    /// hands its partitions to the others but is never reported.
    pub fn greet_with(
        &mut self,
        w: usize,
        pid: u32,
        flags: u32,
        now: Instant,
    ) -> (Greeting, Vec<Queued>) {
        {
            let wk = &mut self.workers[w];
            wk.away = flags & wire::ack_flag::AWAY != 0;
            wk.remote = flags & wire::ack_flag::REMOTE != 0;
        }
        // An empty slot says nothing of when the workers started.
        if flags & wire::ack_flag::AWAY == 0 {
            self.first_greeting.get_or_insert(now);
        }
        let previous = self.workers[w].incarnation.replace(pid);
        let kind = match previous {
            None => Greeting::First,
            Some(p) if p == pid => Greeting::Again,
            Some(_) => Greeting::Restarted,
        };
        let mut lost = Vec::new();
        {
            let wk = &mut self.workers[w];
            wk.last_progress = Some(now);
            if kind == Greeting::Again {
                return (kind, lost);
            }
            wk.suspect_since = None;
            wk.reported = false;
        }
        let old = std::mem::take(&mut self.workers[w].in_flight);
        for f in old {
            if !self.held_elsewhere(f.id(), w) {
                lost.push(f.queued);
            }
        }
        (kind, lost)
    }

    fn held_elsewhere(&self, id: u64, w: usize) -> bool {
        self.workers
            .iter()
            .enumerate()
            .any(|(v, wk)| v != w && wk.in_flight.iter().any(|f| f.id() == id))
    }

    /// Whether partition `id` has been answered or is on its way to a worker.
    pub fn known(&self, id: u64) -> bool {
        self.answered.contains(&id)
            || self
                .workers
                .iter()
                .any(|wk| wk.in_flight.iter().any(|f| f.id() == id))
    }

    /// Worker `w` answered partition `id`.
    pub fn answer(&mut self, w: usize, id: u64, now: Instant) -> Answer {
        let mut found = false;
        for (v, wk) in self.workers.iter_mut().enumerate() {
            if let Some(i) = wk.in_flight.iter().position(|f| f.id() == id) {
                let f = wk.in_flight.remove(i).expect("position is in range");
                if v == w {
                    // Its time on this worker: from when it was sent or the
                    // worker's previous answer, whichever is later.
                    let start = wk.last_progress.map_or(f.sent_at, |p| p.max(f.sent_at));
                    let secs = now.saturating_duration_since(start).as_secs_f64();
                    let (t, n, slowest) = self.measured.unwrap_or((0.0, 0, 0.0));
                    self.measured = Some((t + secs, n + f.segments(), slowest.max(secs)));
                }
                found = true;
            }
        }
        // It is alive after all: trusted again, even if already reported
        // (in one process nobody restarts it; across processes the
        // launcher's kill and the restart's greeting follow anyway).
        let wk = &mut self.workers[w];
        wk.last_progress = Some(now);
        wk.suspect_since = None;
        wk.reported = false;
        if found {
            self.answered.insert(id);
            Answer::First
        } else if self.answered.contains(&id) {
            self.late_answers += 1;
            Answer::Late
        } else {
            Answer::Unknown
        }
    }

    /// Forget answers of partitions the latest plan no longer lists.
    pub fn retain_answered(&mut self, live: &HashSet<u64>) {
        self.answered.retain(|k| live.contains(k));
    }

    /// A worker may get new work: it greeted and is not suspect.
    fn available(&self, w: usize) -> bool {
        let wk = &self.workers[w];
        wk.incarnation.is_some() && !wk.away && wk.suspect_since.is_none() && !wk.reported
    }

    /// The available worker with the fewest unanswered partitions (lowest
    /// index on ties), if any.
    pub fn least_loaded(&self) -> Option<usize> {
        self.next_worker(Windows {
            local: usize::MAX,
            remote: usize::MAX,
        })
    }

    /// The worker the next partition goes to: of the available workers
    /// below their window, the one with the fewest unanswered partitions
    /// (lowest index on ties), if any.
    pub fn next_worker(&self, windows: Windows) -> Option<usize> {
        (0..self.workers.len())
            .filter(|&w| self.available(w))
            .filter(|&w| {
                let wk = &self.workers[w];
                let window = if wk.remote {
                    windows.remote
                } else {
                    windows.local
                };
                wk.in_flight.len() < window
            })
            .min_by_key(|&w| (self.workers[w].in_flight.len(), w))
    }

    pub fn load(&self, w: usize) -> usize {
        self.workers[w].in_flight.len()
    }

    /// Partitions sent and not answered.
    pub fn outstanding(&self) -> usize {
        self.workers.iter().map(|wk| wk.in_flight.len()).sum()
    }

    /// Every worker greeted and none is suspect: closing the stream will
    /// reach each of them.
    /// An away or remote slot is served by the run's gateway, which is
    /// there to hear the end whatever became of the remote worker.
    pub fn all_healthy(&self) -> bool {
        (0..self.workers.len()).all(|w| {
            let wk = &self.workers[w];
            self.available(w) || (wk.incarnation.is_some() && (wk.away || wk.remote))
        })
    }

    pub fn sent(&mut self, w: usize, queued: Queued, now: Instant) {
        let wk = &mut self.workers[w];
        if wk.in_flight.is_empty() {
            // Idle until now: its clock for this partition starts here.
            wk.last_progress = Some(now);
        }
        wk.in_flight.push_back(InFlight {
            queued,
            sent_at: now,
        });
    }

    /// The deadline of a partition of `segments` segments.
    pub fn deadline(&self, segments: u64) -> Duration {
        match self.measured {
            None => self.deadlines.first.max(self.deadlines.floor),
            Some((t, n, slowest)) => {
                let f = self.deadlines.factor;
                let by_size = f * t / n.max(1) as f64 * segments as f64;
                Duration::from_secs_f64(by_size.max(f / 4.0 * slowest)).max(self.deadlines.floor)
            }
        }
    }

    /// Looks at the clocks: the partitions to hand to other workers (oldest
    /// first), and the workers to report as stalled.
    pub fn check(&mut self, now: Instant) -> (Vec<Queued>, Vec<Stalled>) {
        let mut redo = Vec::new();
        let mut stalled = Vec::new();
        for w in 0..self.workers.len() {
            let wk = &self.workers[w];
            if wk.reported {
                continue;
            }
            if wk.incarnation.is_none() {
                if let Some(first) = self.first_greeting {
                    let behind = now.saturating_duration_since(first);
                    if behind > self.deadlines.greeting {
                        self.workers[w].reported = true;
                        self.stalled_reported += 1;
                        stalled.push(Stalled {
                            worker: w,
                            pid: None,
                            silent_for: behind,
                        });
                    }
                }
                continue;
            }
            if let Some(since) = wk.suspect_since {
                // A second deadline of silence: report it.
                let longest = wk
                    .in_flight
                    .iter()
                    .map(InFlight::segments)
                    .max()
                    .unwrap_or(0);
                let from = wk.last_progress.unwrap_or(since);
                let silent = now.saturating_duration_since(from);
                if now.saturating_duration_since(since) > self.deadline(longest)
                    && silent > self.deadlines.stall
                {
                    let pid = wk.incarnation;
                    if wk.remote {
                        // Nobody here can restart it: it stays without work
                        // until it answers, or its gateway says it is gone.
                        self.workers[w].reported = true;
                        continue;
                    }
                    self.workers[w].reported = true;
                    self.stalled_reported += 1;
                    stalled.push(Stalled {
                        worker: w,
                        pid,
                        silent_for: silent,
                    });
                }
                continue;
            }
            let Some(head) = wk.in_flight.front() else {
                continue;
            };
            let started = wk
                .last_progress
                .map_or(head.sent_at, |p| p.max(head.sent_at));
            if now.saturating_duration_since(started) <= self.deadline(head.segments()) {
                continue;
            }
            self.workers[w].suspect_since = Some(now);
            let ids: Vec<u64> = self.workers[w].in_flight.iter().map(InFlight::id).collect();
            for id in ids {
                if !self.held_elsewhere(id, w) {
                    let f = self.workers[w]
                        .in_flight
                        .iter()
                        .find(|f| f.id() == id)
                        .expect("listed above");
                    redo.push(f.queued.clone());
                    self.deadline_redispatched += 1;
                }
            }
        }
        (redo, stalled)
    }

    /// Worker `w` is stalled, found otherwise than by a deadline (its
    /// handshake timed out): it gets nothing until it greets again.
    pub fn mark_stalled(&mut self, w: usize) {
        if !self.workers[w].reported {
            self.workers[w].reported = true;
            self.stalled_reported += 1;
        }
    }

    /// The process id of worker `w`'s latest greeting.
    pub fn incarnation(&self, w: usize) -> Option<u32> {
        self.workers[w].incarnation
    }

    /// Whether worker `w` is past its deadline (for reports).
    pub fn is_suspect(&self, w: usize) -> bool {
        self.workers[w].suspect_since.is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn part(id: u64, segments: u32) -> Queued {
        (
            id,
            Vec::new(),
            PartitionHeader {
                partition: id,
                core_segments: segments,
                ..Default::default()
            },
        )
    }

    fn ms(t: Instant, n: u64) -> Instant {
        t + Duration::from_millis(n)
    }

    /// Workers 0 and 1 (pids 10 and 11), both greeted at `t`.
    fn two_greeted_workers(t: Instant) -> Dispatcher {
        let mut d = Dispatcher::new(2, deadlines());
        d.greet(0, 10, t);
        d.greet(1, 11, t);
        d
    }

    fn deadlines() -> Deadlines {
        Deadlines {
            floor: Duration::from_millis(100),
            factor: 4.0,
            first: Duration::from_secs(5),
            greeting: Duration::from_secs(2),
            stall: Duration::from_millis(800),
        }
    }

    #[test]
    fn only_greeted_workers_get_work() {
        let t = Instant::now();
        let mut d = Dispatcher::new(2, deadlines());
        assert_eq!(d.least_loaded(), None);
        d.greet(1, 11, t);
        assert_eq!(d.least_loaded(), Some(1));
        d.sent(1, part(7, 10), t);
        d.greet(0, 10, t);
        assert_eq!(d.least_loaded(), Some(0), "the idle worker first");
    }

    #[test]
    fn a_silent_worker_loses_its_partitions_at_the_deadline_and_is_reported_after_a_second() {
        let t = Instant::now();
        let mut d = two_greeted_workers(t);
        // 100 segments in 100 ms: 1 ms per segment, so 100 segments get 400 ms.
        d.sent(0, part(1, 100), t);
        assert_eq!(d.answer(0, 1, ms(t, 100)), Answer::First);
        assert_eq!(d.deadline(100), Duration::from_millis(400));
        d.sent(0, part(2, 100), ms(t, 100));
        d.sent(0, part(3, 100), ms(t, 100));
        let (redo, stalled) = d.check(ms(t, 450));
        assert!(redo.is_empty() && stalled.is_empty(), "not yet");
        let (redo, stalled) = d.check(ms(t, 600));
        assert_eq!(redo.iter().map(|q| q.0).collect::<Vec<_>>(), [2, 3]);
        assert!(stalled.is_empty());
        assert_eq!(d.least_loaded(), Some(1), "the suspect gets nothing new");
        d.sent(1, redo[0].clone(), ms(t, 600));
        d.sent(1, redo[1].clone(), ms(t, 600));
        // Only once: the check does not hand them out again.
        assert!(d.check(ms(t, 700)).0.is_empty());
        assert_eq!(d.answer(1, 2, ms(t, 700)), Answer::First);
        let (_, stalled) = d.check(ms(t, 1100));
        assert_eq!(stalled.len(), 1);
        assert_eq!(stalled[0].worker, 0);
        assert_eq!(stalled[0].pid, Some(10));
        assert!(d.check(ms(t, 2000)).1.is_empty(), "reported once");
        assert_eq!(d.answer(1, 3, ms(t, 1200)), Answer::First);
        assert_eq!(d.outstanding(), 0);
        assert!(!d.all_healthy(), "the stalled worker must be back first");
        // Restarted: nothing of its old incarnation is sent again (answered elsewhere).
        let (g, lost) = d.greet(0, 20, ms(t, 1500));
        assert_eq!(g, Greeting::Restarted);
        assert!(lost.is_empty());
        assert!(d.all_healthy());
    }

    #[test]
    fn the_first_answer_wins_and_a_late_one_is_counted() {
        let t = Instant::now();
        let mut d = two_greeted_workers(t);
        d.sent(0, part(1, 10), t);
        assert_eq!(d.answer(0, 1, ms(t, 10)), Answer::First);
        d.sent(0, part(2, 10), ms(t, 10));
        let (redo, _) = d.check(ms(t, 500));
        assert_eq!(redo.len(), 1);
        d.sent(1, redo[0].clone(), ms(t, 500));
        assert_eq!(d.answer(1, 2, ms(t, 510)), Answer::First);
        // The slow worker answers after all: counted, and trusted again.
        assert_eq!(d.answer(0, 2, ms(t, 520)), Answer::Late);
        assert_eq!(d.late_answers, 1);
        assert!(!d.is_suspect(0));
        assert_eq!(d.answer(0, 99, ms(t, 530)), Answer::Unknown);
    }

    #[test]
    fn a_reported_worker_that_answers_after_all_is_trusted_again() {
        let t = Instant::now();
        let mut d = two_greeted_workers(t);
        d.sent(0, part(1, 10), t);
        assert_eq!(d.answer(0, 1, ms(t, 10)), Answer::First);
        d.sent(0, part(2, 10), ms(t, 10));
        let (redo, _) = d.check(ms(t, 600));
        d.sent(1, redo[0].clone(), ms(t, 600));
        assert_eq!(d.answer(1, 2, ms(t, 610)), Answer::First);
        let (_, stalled) = d.check(ms(t, 2000));
        assert_eq!(stalled.len(), 1, "slow enough to be reported");
        assert!(!d.all_healthy());
        // No one restarts it (an in-process run): its late answer is enough.
        assert_eq!(d.answer(0, 2, ms(t, 2500)), Answer::Late);
        assert!(d.all_healthy(), "the run can end");
        assert_eq!(d.least_loaded(), Some(0));
    }

    #[test]
    fn a_restarted_worker_gets_back_only_what_no_one_else_holds() {
        let t = Instant::now();
        let mut d = two_greeted_workers(t);
        d.sent(0, part(1, 10), t);
        d.sent(0, part(2, 10), t);
        d.sent(1, part(2, 10), t);
        let (g, lost) = d.greet(0, 12, ms(t, 5));
        assert_eq!(g, Greeting::Restarted);
        assert_eq!(lost.iter().map(|q| q.0).collect::<Vec<_>>(), [1]);
        let (g, lost) = d.greet(1, 11, ms(t, 6));
        assert_eq!(g, Greeting::Again);
        assert!(lost.is_empty());
        assert_eq!(d.load(1), 1);
    }

    #[test]
    fn a_worker_that_never_greets_is_reported_after_the_greeting_deadline() {
        let t = Instant::now();
        let mut d = Dispatcher::new(2, deadlines());
        d.greet(0, 10, t);
        assert!(d.check(ms(t, 1900)).1.is_empty());
        let (_, stalled) = d.check(ms(t, 2100));
        assert_eq!(
            stalled,
            [Stalled {
                worker: 1,
                pid: None,
                silent_for: Duration::from_millis(2100)
            }]
        );
        assert!(!d.all_healthy());
        d.greet(1, 21, ms(t, 2500));
        assert!(d.all_healthy());
    }

    #[test]
    fn before_any_answer_the_first_deadline_holds() {
        let t = Instant::now();
        let mut d = Dispatcher::new(1, deadlines());
        d.greet(0, 10, t);
        d.sent(0, part(1, 1000), t);
        assert!(d.check(ms(t, 4900)).0.is_empty());
        assert_eq!(d.check(ms(t, 5100)).0.len(), 1);
    }

    #[test]
    fn a_busy_worker_is_timed_from_its_previous_answer() {
        let t = Instant::now();
        let mut d = two_greeted_workers(t);
        d.sent(0, part(1, 100), t);
        d.sent(0, part(2, 100), t);
        // Partition 1 took 100 ms; partition 2 waited behind it.
        assert_eq!(d.answer(0, 1, ms(t, 100)), Answer::First);
        // 2 started at 100 ms: its 400 ms deadline is at 500 ms, not 400.
        assert!(d.check(ms(t, 450)).0.is_empty());
        assert_eq!(d.answer(0, 2, ms(t, 200)), Answer::First);
        assert!(d.check(ms(t, 10_000)).0.is_empty(), "idle is not stalled");
    }

    #[test]
    fn an_away_slot_is_healthy_and_gets_nothing_until_a_worker_takes_it() {
        let t = Instant::now();
        let mut d = Dispatcher::new(2, deadlines());
        d.greet(0, 10, t);
        d.greet_with(1, 900, wire::ack_flag::AWAY, t);
        assert!(d.all_healthy(), "the end of stream may go to an empty slot");
        d.sent(0, part(1, 10), t);
        assert_eq!(
            d.least_loaded(),
            Some(0),
            "the busy local worker, not the empty slot"
        );
        let (kind, lost) = d.greet_with(1, 901, wire::ack_flag::REMOTE, ms(t, 10));
        assert_eq!(kind, Greeting::Restarted);
        assert!(lost.is_empty());
        assert_eq!(d.least_loaded(), Some(1), "a remote worker took the slot");
    }

    #[test]
    fn a_remote_worker_gets_work_up_to_its_own_window() {
        // Partitions dispatched until no worker has room: (local, remote) loads.
        let fill = |local: usize, remote: usize| {
            let t = Instant::now();
            let mut d = Dispatcher::new(2, deadlines());
            d.greet(0, 10, t);
            d.greet_with(1, 901, wire::ack_flag::REMOTE, t);
            let windows = Windows { local, remote };
            let mut id = 0;
            // Bounded, so a window that never fills fails instead of hanging.
            while let Some(w) = d.next_worker(windows).filter(|_| id < 100) {
                id += 1;
                d.sent(w, part(id, 10), t);
            }
            (d.load(0), d.load(1))
        };
        assert_eq!(fill(2, 4), (2, 4), "the remote worker's own window");
        assert_eq!(fill(2, 2), (2, 2));
    }

    #[test]
    fn an_away_slot_does_not_start_the_greeting_clock() {
        let t = Instant::now();
        let mut d = Dispatcher::new(2, deadlines());
        d.greet_with(1, 900, wire::ack_flag::AWAY, t);
        assert!(d.check(ms(t, 60_000)).1.is_empty());
    }

    #[test]
    fn a_silent_remote_worker_loses_its_partitions_but_is_never_reported() {
        let t = Instant::now();
        let mut d = Dispatcher::new(2, deadlines());
        d.greet(0, 10, t);
        d.greet_with(1, 901, wire::ack_flag::REMOTE, t);
        d.sent(1, part(7, 100), t);
        let (redo, stalled) = d.check(ms(t, 5100));
        assert_eq!(
            redo.len(),
            1,
            "past the first deadline it goes to another worker"
        );
        assert!(stalled.is_empty());
        let (_, stalled) = d.check(ms(t, 60_000));
        assert!(
            stalled.is_empty(),
            "the launcher cannot restart a remote host"
        );
        assert_eq!(d.least_loaded(), Some(0));
        assert!(d.all_healthy(), "its gateway slot still hears the end");
        // The gateway says it is gone: what it held is lost with it.
        d.sent(0, part(7, 100), ms(t, 5100));
        let (kind, lost) = d.greet_with(1, 902, wire::ack_flag::AWAY, ms(t, 60_000));
        assert_eq!(kind, Greeting::Restarted);
        assert!(lost.is_empty(), "partition 7 is held by worker 0 now");
    }
}

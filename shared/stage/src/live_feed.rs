//! The live view's copy of a stream, thinned at its producer to what a
//! screen shows.
//!
//! `lintel run --foxglove` gives the scan reader and the segmenter a second
//! output read by the label aggregator, which serves the view. Sent batch
//! for batch, that copy doubled the producers' sends and woke the
//! aggregator for every scan (+25 ms of its CPU on office.mcap at
//! `--rate 0`, with nobody connected). A viewer draws the latest scan and
//! the latest state of each segment, so each feed sends at most one frame
//! per [`LIVE_FRAME_PERIOD`]: the newest scan, or every segment changed
//! since the last frame (the latest version of each), and at the end what
//! is still pending. Nothing the pipeline reads is thinned; the skipped
//! scans and the coalesced segment versions are counted.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use anyhow::Result;
use bus::{Node, Output};
use wire::{segment_flag, ScanHeader, Scans, SegmentBatchHeader, Segments, WireSegment};

/// At most this often a feed sends a frame: a display's rate (30 Hz).
pub const LIVE_FRAME_PERIOD: Duration = Duration::from_nanos(1_000_000_000 / 30);

/// The most segments one batch of a frame holds (as a segment map's
/// source sends them).
const FRAME_CHUNK: usize = 1 << 16;

/// The scan reader's live output.
pub const LIVE_SCANS: &str = "live_scans";
/// The segmenter's live output.
pub const LIVE_SEGMENTS: &str = "live_segments";

/// When the next frame may go: never twice within one period.
#[derive(Debug, Clone)]
pub struct FrameClock {
    period: Duration,
    last: Option<Instant>,
}

impl FrameClock {
    pub fn new(period: Duration) -> FrameClock {
        FrameClock { period, last: None }
    }

    /// Whether a frame may go at `now`; if so, `now` is its time.
    pub fn due(&mut self, now: Instant) -> bool {
        match self.last {
            Some(t) if now.saturating_duration_since(t) < self.period => false,
            _ => {
                self.last = Some(now);
                true
            }
        }
    }
}

/// The newest scan, sent at most once a period.
pub struct ScanFeed {
    out: Output<Scans>,
    clock: FrameClock,
    pending: Option<(ScanHeader, Vec<f32>)>,
    offered: u64,
    sent: u64,
}

impl ScanFeed {
    /// The feed, if this node's graph has a live view (its output
    /// [`LIVE_SCANS`] is wired).
    pub fn open(node: &Node) -> Result<Option<ScanFeed>> {
        if !node.config().outputs.contains_key(LIVE_SCANS) {
            return Ok(None);
        }
        Ok(Some(ScanFeed {
            out: node.output::<Scans>(LIVE_SCANS)?,
            clock: FrameClock::new(LIVE_FRAME_PERIOD),
            pending: None,
            offered: 0,
            sent: 0,
        }))
    }

    /// A scan as the pipeline got it: sent if a frame is due, else kept
    /// until the next one (replacing an older kept scan).
    pub fn offer(&mut self, header: ScanHeader, ranges: &[f32]) -> Result<()> {
        self.offered += 1;
        if self.clock.due(Instant::now()) {
            self.pending = None;
            self.out.send(header, ranges)?;
            self.sent += 1;
        } else {
            let (h, r) = self.pending.get_or_insert_with(|| (header, Vec::new()));
            *h = header;
            r.clear();
            r.extend_from_slice(ranges);
        }
        Ok(())
    }

    /// End of stream: the last scan kept is sent, the output closed, and
    /// the counts noted on `node`.
    pub fn finish(mut self, node: &Node) -> Result<()> {
        if let Some((h, r)) = self.pending.take() {
            self.out.send(h, &r)?;
            self.sent += 1;
        }
        self.out.close()?;
        node.count("live_scans_sent", self.sent);
        node.count("live_scans_skipped", self.offered - self.sent);
        Ok(())
    }
}

/// Segments changed since the last frame, the latest version of each,
/// sent at most once a period; when a viewer subscribes (the feed is a live
/// edge, so it missed what went before), the next frame also holds every
/// segment so far.
pub struct SegmentFeed {
    out: Output<Segments>,
    clock: FrameClock,
    pending: BTreeMap<u64, WireSegment>,
    offered: u64,
    sent: u64,
    frames: u64,
    /// The latest version of every segment not retired: what a viewer that
    /// arrives late is sent first.
    current: BTreeMap<u64, WireSegment>,
    /// Subscribers of the live output when last looked at.
    viewers: usize,
    /// Segments sent again for viewers that arrived late.
    resent: u64,
}

impl SegmentFeed {
    /// The feed, if this node's graph has a live view (its output
    /// [`LIVE_SEGMENTS`] is wired).
    pub fn open(node: &Node) -> Result<Option<SegmentFeed>> {
        if !node.config().outputs.contains_key(LIVE_SEGMENTS) {
            return Ok(None);
        }
        Ok(Some(SegmentFeed {
            out: node.output::<Segments>(LIVE_SEGMENTS)?,
            clock: FrameClock::new(LIVE_FRAME_PERIOD),
            pending: BTreeMap::new(),
            offered: 0,
            sent: 0,
            frames: 0,
            current: BTreeMap::new(),
            viewers: 0,
            resent: 0,
        }))
    }

    /// Segments as the pipeline got them (settled or retired).
    pub fn offer(&mut self, segments: &[WireSegment]) -> Result<()> {
        self.offered += segments.len() as u64;
        for s in segments {
            self.pending.insert(s.id, *s);
            match s.flags & segment_flag::RETIRED != 0 {
                true => self.current.remove(&s.id),
                false => self.current.insert(s.id, *s),
            };
        }
        // A viewer that arrived since (the feed is a live edge: it missed
        // what went before) gets the map so far in the next frame.
        let viewers = self.out.subscribers(0).unwrap_or(0);
        if viewers > self.viewers {
            for (id, s) in &self.current {
                if self.pending.insert(*id, *s).is_none() {
                    self.resent += 1;
                }
            }
        }
        self.viewers = viewers;
        if !self.pending.is_empty() && self.clock.due(Instant::now()) {
            self.flush()?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<()> {
        let frame: Vec<WireSegment> = std::mem::take(&mut self.pending).into_values().collect();
        for chunk in frame.chunks(FRAME_CHUNK) {
            self.out.send(SegmentBatchHeader::default(), chunk)?;
            self.frames += 1;
        }
        self.sent += frame.len() as u64;
        Ok(())
    }

    /// End of stream: what is pending is sent, the output closed, and the
    /// counts noted on `node`.
    pub fn finish(mut self, node: &Node) -> Result<()> {
        if !self.pending.is_empty() {
            self.flush()?;
        }
        self.out.close()?;
        node.count("live_segment_frames", self.frames);
        node.count("live_segments_resent", self.resent);
        node.count(
            "live_segment_versions_coalesced",
            (self.offered + self.resent).saturating_sub(self.sent),
        );
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bus::{Event, InputSpec, NodeConfig, OutputSpec, Transport};
    use std::sync::Arc;

    /// A producer with `port` wired to a consumer reading it as `port` (a
    /// node stays on its thread: the viewer is made where it reads).
    fn pair(port: &str) -> (Node, impl FnOnce() -> Node + Send) {
        let hub = Arc::new(bus::local::Hub::new());
        let mut a = NodeConfig::new("producer", 0, 1, Transport::InProcess);
        a.outputs.insert(
            port.into(),
            OutputSpec {
                services: vec![format!("producer/{port}")],
                wake: vec!["viewer".into()],
                subscribers: 1,
                live: false,
            },
        );
        let mut b = NodeConfig::new("viewer", 0, 1, Transport::InProcess);
        b.inputs.insert(
            port.into(),
            InputSpec {
                service: format!("producer/{port}"),
                publishers: 1,
                live: false,
            },
        );
        let producer = Node::in_process(a, hub.clone()).unwrap();
        (producer, move || Node::in_process(b, hub).unwrap())
    }

    #[test]
    fn a_node_without_the_live_output_has_no_feed() {
        let (producer, _) = pair("scans");
        assert!(ScanFeed::open(&producer).unwrap().is_none());
        assert!(SegmentFeed::open(&producer).unwrap().is_none());
    }

    #[test]
    fn the_scan_feed_sends_the_first_and_the_last_scan_and_at_most_one_a_period() {
        let (producer, viewer) = pair(LIVE_SCANS);
        let reader = std::thread::spawn(move || {
            let viewer = viewer();
            let mut input = viewer.input::<Scans>(LIVE_SCANS).unwrap();
            let mut seen = Vec::new();
            while let Event::Input(b) = input.recv().unwrap() {
                assert_eq!(b.items(), &[b.header().scan_index as f32; 3]);
                seen.push(b.header().scan_index);
            }
            seen
        });
        let mut feed = ScanFeed::open(&producer).unwrap().expect("wired");
        let start = Instant::now();
        for i in 0..2000u64 {
            let h = ScanHeader {
                scan_index: i,
                ..Default::default()
            };
            feed.offer(h, &[i as f32; 3]).unwrap();
        }
        let elapsed = start.elapsed();
        feed.finish(&producer).unwrap();
        let stats = producer.finish().unwrap();
        let seen = reader.join().unwrap();
        assert_eq!(seen.first(), Some(&0));
        assert_eq!(seen.last(), Some(&1999), "the last scan is never skipped");
        assert!(seen.windows(2).all(|w| w[0] < w[1]), "in order: {seen:?}");
        let most = 2 + (elapsed.as_nanos() / LIVE_FRAME_PERIOD.as_nanos()) as usize;
        assert!(seen.len() <= most, "{} frames in {elapsed:?}", seen.len());
        assert_eq!(stats.counters["live_scans_sent"], seen.len() as u64);
        assert_eq!(
            stats.counters["live_scans_skipped"],
            2000 - seen.len() as u64
        );
    }

    #[test]
    fn the_segment_feed_delivers_the_latest_version_of_every_segment() {
        let (producer, viewer) = pair(LIVE_SEGMENTS);
        let reader = std::thread::spawn(move || {
            let viewer = viewer();
            let mut input = viewer.input::<Segments>(LIVE_SEGMENTS).unwrap();
            let mut latest = BTreeMap::new();
            while let Event::Input(b) = input.recv().unwrap() {
                for s in b.items() {
                    latest.insert(s.id, s.revision);
                }
            }
            latest
        });
        let mut feed = SegmentFeed::open(&producer).unwrap().expect("wired");
        // 100 segments, each revised 20 times, one batch a revision.
        for revision in 0..20u32 {
            let batch: Vec<WireSegment> = (0..100u64)
                .map(|id| WireSegment {
                    id,
                    revision,
                    ..Default::default()
                })
                .collect();
            feed.offer(&batch).unwrap();
        }
        feed.finish(&producer).unwrap();
        let stats = producer.finish().unwrap();
        let latest = reader.join().unwrap();
        assert_eq!(latest.len(), 100);
        assert!(latest.values().all(|&r| r == 19), "{latest:?}");
        let frames = stats.counters["live_segment_frames"];
        assert!((1..=20).contains(&frames));
        assert_eq!(
            stats.counters["live_segment_versions_coalesced"],
            2000 - 100 * frames,
            "every frame but the coalesced versions"
        );
    }

    /// Over shared memory, as in a run: the feed is a live edge, so a viewer
    /// that subscribes late missed the frames before, and gets the map so
    /// far (without the retired segments) with the next one.
    #[test]
    fn a_late_viewer_gets_the_map_so_far() {
        let prefix = bus::ipc::run_prefix(std::process::id(), "latefeed");
        let service = format!("producer/{LIVE_SEGMENTS}");
        let mut services = bus::ipc::RunServices::new(&prefix).unwrap();
        services.create_edge::<Segments>(&service).unwrap();
        services.create_wake("viewer").unwrap();
        services.create_wake("producer").unwrap();
        let transport = Transport::Ipc {
            prefix: prefix.clone(),
        };
        let mut a = NodeConfig::new("producer", 0, 1, transport.clone());
        a.outputs.insert(
            LIVE_SEGMENTS.into(),
            OutputSpec {
                services: vec![service.clone()],
                wake: vec!["viewer".into()],
                subscribers: 1,
                live: true,
            },
        );
        let mut b = NodeConfig::new("viewer", 0, 1, transport);
        b.inputs.insert(
            LIVE_SEGMENTS.into(),
            InputSpec {
                service,
                publishers: 1,
                live: true,
            },
        );
        let producer = Node::from_config(a).unwrap();
        let mut feed = SegmentFeed::open(&producer).unwrap().expect("wired");
        let segment = |id: u64, flags: u8| WireSegment {
            id,
            flags,
            ..Default::default()
        };
        // Ten segments with nobody watching, then one of them retired.
        let early: Vec<WireSegment> = (0..10).map(|id| segment(id, 0)).collect();
        feed.offer(&early).unwrap();
        feed.offer(&[segment(3, wire::segment_flag::RETIRED)])
            .unwrap();
        let viewer = Node::from_config(b).unwrap();
        let mut input = viewer.input::<Segments>(LIVE_SEGMENTS).unwrap();
        feed.offer(&[segment(10, 0)]).unwrap();
        // The next frame (due at the feed's pace; here at once), read while
        // the producer lives, as the aggregator reads a running segmenter.
        feed.flush().unwrap();
        let mut shown = std::collections::BTreeSet::new();
        let mut deleted = std::collections::BTreeSet::new();
        while let Some(Event::Input(b)) = input.try_recv().unwrap() {
            for s in b.items() {
                match s.flags & wire::segment_flag::RETIRED != 0 {
                    true => deleted.insert(s.id),
                    false => shown.insert(s.id),
                };
            }
        }
        feed.finish(&producer).unwrap();
        let mut want: std::collections::BTreeSet<u64> = (0..=10).collect();
        want.remove(&3);
        assert_eq!(shown, want, "every segment so far, and the new one");
        assert!(deleted.is_subset(&[3].into()), "{deleted:?}");
        let stats = producer.finish().unwrap();
        assert!(stats.counters["live_segments_resent"] >= 9);
        drop((input, viewer, services));
        bus::ipc::remove_run_files(&prefix);
    }

    #[test]
    fn a_frame_is_due_once_a_period() {
        let mut c = FrameClock::new(Duration::from_millis(30));
        let t = Instant::now();
        assert!(c.due(t));
        assert!(!c.due(t + Duration::from_millis(10)));
        assert!(!c.due(t + Duration::from_millis(29)));
        assert!(c.due(t + Duration::from_millis(30)));
        assert!(!c.due(t + Duration::from_millis(59)));
        assert!(c.due(t + Duration::from_millis(100)));
    }
}

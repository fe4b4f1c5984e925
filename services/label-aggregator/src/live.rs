//! The live view of a run (`lintel run --foxglove [ADDR]`): the Foxglove
//! SDK's WebSocket server, hosted by the label aggregator, which is where the
//! labels are; the launcher also feeds it the scans (with their poses) and
//! the settled segments, on edges that exist only in a live run.
//!
//! Channels (the SDK's protobuf schemas):
//! - `/scan` `foxglove.LaserScan` in frame `laser`, as replayed;
//! - `/tf` `foxglove.FrameTransform` `map` → `laser`, the laser pose at
//!   each scan, and `/pose` `foxglove.PoseInFrame`, the same pose;
//! - `/segments` `foxglove.SceneUpdate`: one entity per map segment as it
//!   settles (grey), deleted when the segmenter retires it;
//! - `/labels` `foxglove.SceneUpdate`: one entity per partition as it is
//!   classified, a line list per label in the label's colour (the pictures'
//!   palette). A client that subscribes mid-run first gets every partition
//!   classified so far.
//!
//! With nobody watching it costs the run nothing: the scan reader's and the
//! segmenter's feeds are live edges, which never wait for the aggregator,
//! and the aggregator opens them only once a client subscribes to what they
//! carry (`/scan`, `/tf` or `/pose`; `/segments`).
//!
//! Never in the way of the run: the aggregator hands frames to a publisher
//! thread through a bounded queue and never waits on it (a frame that finds
//! it full is dropped and counted); nothing is built for a channel no client
//! subscribes to, except the labels' state for late subscribers (one copy
//! of each core label). The SDK's server then gives every client its own
//! bounded queue and drops that client's oldest frames when it falls behind,
//! so a slow client never holds up the others or the aggregator.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

use crossbeam_channel::{Receiver, Sender, TrySendError};
use foxglove::schemas::{
    line_primitive, scene_entity_deletion, Color, FrameTransform, KeyValuePair, LaserScan,
    LinePrimitive, Point3, Pose, PoseInFrame, Quaternion, SceneEntity, SceneEntityDeletion,
    SceneUpdate, Timestamp, Vector3,
};
use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{Channel, ChannelBuilder, Context, WebSocketServer, WebSocketServerHandle};
use geometry::Label;
use wire::{segment_flag, ScanHeader, WireLabel, WireSegment};

/// The address `lintel run --foxglove` serves on without one.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// Frames the aggregator may have handed over and the publisher not yet
/// sent: past this they are dropped (and counted), never waited for.
pub const QUEUE_FRAMES: usize = 1024;

/// Messages the SDK's server keeps for each client before it drops that
/// client's oldest.
pub const CLIENT_BACKLOG: usize = 1024;

/// The frame of the scans, and of the poses' child.
pub const LASER_FRAME: &str = "laser";
/// The frame of the map, the labels and the poses.
pub const MAP_FRAME: &str = "map";

#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    #[error("--foxglove {0}: not an address HOST:PORT with an IP host (e.g. 127.0.0.1:8765)")]
    BadAddress(String),
    #[error("starting the Foxglove WebSocket server on {addr}: {source}")]
    Start {
        addr: String,
        source: foxglove::FoxgloveError,
    },
    #[error("starting the live view's publisher thread: {0}")]
    Thread(std::io::Error),
}

/// What the live view did, for the end of the run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LiveStats {
    /// Frames the publisher sent to the server (to every subscribed client).
    pub published: u64,
    /// Frames dropped because the publisher was behind (the queue was full).
    pub dropped: u64,
    /// Clients that connected.
    pub clients: u64,
}

enum Frame {
    Scan(ScanHeader, Vec<f32>),
    Segments(Vec<WireSegment>),
    Labels(u64, Vec<WireLabel>),
}

struct Channels {
    scan: Channel<LaserScan>,
    tf: Channel<FrameTransform>,
    pose: Channel<PoseInFrame>,
    segments: Channel<SceneUpdate>,
    labels: Channel<SceneUpdate>,
}

impl Channels {
    fn new(ctx: &Arc<Context>) -> Channels {
        Channels {
            scan: ChannelBuilder::new("/scan").context(ctx).build(),
            tf: ChannelBuilder::new("/tf").context(ctx).build(),
            pose: ChannelBuilder::new("/pose").context(ctx).build(),
            segments: ChannelBuilder::new("/segments").context(ctx).build(),
            labels: ChannelBuilder::new("/labels").context(ctx).build(),
        }
    }

    fn wants_scans(&self) -> bool {
        self.scan.has_sinks() || self.tf.has_sinks() || self.pose.has_sinks()
    }
}

/// Notes clients and their subscriptions to `/labels` and `/segments`.
struct Listener {
    clients: AtomicU64,
    /// A client subscribed to `/labels`: send it the map so far.
    resend_labels: AtomicBool,
    /// A client subscribed to `/segments`: send it the segments so far.
    resend_segments: AtomicBool,
}

impl ServerListener for Listener {
    fn on_subscribe(&self, _client: Client, channel: ChannelView) {
        match channel.topic() {
            "/labels" => self.resend_labels.store(true, Ordering::Release),
            "/segments" => self.resend_segments.store(true, Ordering::Release),
            _ => {}
        }
    }

    fn on_client_connect(&self) {
        self.clients.fetch_add(1, Ordering::Relaxed);
    }
}

/// The live view: a WebSocket server and the thread that feeds it.
pub struct LiveView {
    /// The SDK's server and channels hold their context weakly: it lives
    /// as long as the view.
    _context: Arc<Context>,
    addr: SocketAddr,
    channels: Arc<Channels>,
    listener: Arc<Listener>,
    tx: Option<Sender<Frame>>,
    publisher: Option<JoinHandle<u64>>,
    server: Option<WebSocketServerHandle>,
    dropped: u64,
}

impl LiveView {
    /// Serve on `addr` (`HOST:PORT`; port 0 takes a free one, see
    /// [`addr`](Self::addr)).
    pub fn start(addr: &str) -> Result<LiveView, LiveError> {
        let want: SocketAddr = addr
            .parse()
            .map_err(|_| LiveError::BadAddress(addr.to_string()))?;
        // Its own context: only this view's channels, whatever else the
        // process does with the SDK.
        let ctx = Context::new();
        let channels = Arc::new(Channels::new(&ctx));
        let listener = Arc::new(Listener {
            clients: AtomicU64::new(0),
            resend_labels: AtomicBool::new(false),
            resend_segments: AtomicBool::new(false),
        });
        let server = WebSocketServer::new()
            .name("lintel")
            .context(&ctx)
            .bind(want.ip().to_string(), want.port())
            .message_backlog_size(CLIENT_BACKLOG)
            .listener(listener.clone())
            .start_blocking()
            .map_err(|source| LiveError::Start {
                addr: addr.to_string(),
                source,
            })?;
        let bound = SocketAddr::new(want.ip(), server.port());
        let (tx, rx) = crossbeam_channel::bounded(QUEUE_FRAMES);
        let publisher = {
            let (channels, listener) = (channels.clone(), listener.clone());
            std::thread::Builder::new()
                .name("live-view".into())
                .spawn(move || publish(rx, &channels, &listener))
                .map_err(LiveError::Thread)?
        };
        Ok(LiveView {
            _context: ctx,
            addr: bound,
            channels,
            listener,
            tx: Some(tx),
            publisher: Some(publisher),
            server: Some(server),
            dropped: 0,
        })
    }

    /// Where it serves.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    fn hand_over(&mut self, frame: Frame) {
        let Some(tx) = &self.tx else { return };
        match tx.try_send(frame) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => self.dropped += 1,
        }
    }

    /// Whether a client wants scans or poses (subscribed to `/scan`, `/tf`
    /// or `/pose`).
    pub fn wants_scans(&self) -> bool {
        self.channels.wants_scans()
    }

    /// Whether a client wants the segments as they settle.
    pub fn wants_segments(&self) -> bool {
        self.channels.segments.has_sinks()
    }

    /// A replayed scan (and its pose), if any client wants scans or poses.
    pub fn scan(&mut self, header: &ScanHeader, ranges: &[f32]) {
        if self.channels.wants_scans() {
            self.hand_over(Frame::Scan(*header, ranges.to_vec()));
        }
    }

    /// Segments as they settle. The view keeps the latest of each for
    /// clients that subscribe later, so the aggregator hands over every
    /// frame of a feed it opened for a client (see [`Self::wants_segments`]).
    pub fn segments(&mut self, segments: &[WireSegment]) {
        self.hand_over(Frame::Segments(segments.to_vec()));
    }

    /// The labels of one partition as a worker sent them.
    pub fn labels(&mut self, partition: u64, labels: &[WireLabel]) {
        let core: Vec<WireLabel> = labels.iter().filter(|l| l.is_core()).copied().collect();
        self.hand_over(Frame::Labels(partition, core));
    }

    /// Stop: the queued frames are sent, then the server stops.
    pub fn finish(mut self) -> LiveStats {
        self.tx.take();
        let published = self
            .publisher
            .take()
            .map(|h| h.join().unwrap_or(0))
            .unwrap_or(0);
        if let Some(server) = self.server.take() {
            server.stop().wait_blocking();
        }
        LiveStats {
            published,
            dropped: self.dropped,
            clients: self.listener.clients.load(Ordering::Relaxed),
        }
    }
}

impl Drop for LiveView {
    fn drop(&mut self) {
        self.tx.take();
        if let Some(h) = self.publisher.take() {
            let _ = h.join();
        }
        if let Some(server) = self.server.take() {
            server.stop().wait_blocking();
        }
    }
}

fn timestamp(ns: u64) -> Timestamp {
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

fn color(rgb: [u8; 3]) -> Color {
    Color {
        r: f64::from(rgb[0]) / 255.0,
        g: f64::from(rgb[1]) / 255.0,
        b: f64::from(rgb[2]) / 255.0,
        a: 1.0,
    }
}

/// The colour a label is drawn in, live and in the pictures.
pub fn label_color(label: Label) -> Color {
    color(render::Paint::Label(label).rgb())
}

fn yaw_quaternion(theta: f64) -> Quaternion {
    let h = 0.5 * theta;
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: h.sin(),
        w: h.cos(),
    }
}

fn point(x: f64, y: f64) -> Point3 {
    Point3 { x, y, z: 0.0 }
}

/// The scan as `foxglove.LaserScan` in the laser's frame.
pub fn laser_scan(h: &ScanHeader, ranges: &[f32]) -> LaserScan {
    let n = ranges.len().max(1) - 1;
    LaserScan {
        timestamp: Some(timestamp(h.stamp_ns)),
        frame_id: LASER_FRAME.into(),
        pose: Some(Pose {
            position: Some(Vector3::default()),
            orientation: Some(yaw_quaternion(0.0)),
        }),
        start_angle: f64::from(h.angle_min),
        end_angle: f64::from(h.angle_min) + f64::from(h.angle_increment) * n as f64,
        ranges: ranges.iter().map(|&r| f64::from(r)).collect(),
        intensities: Vec::new(),
    }
}

/// The laser's pose at the scan, `map` → `laser`.
pub fn laser_transform(h: &ScanHeader) -> FrameTransform {
    FrameTransform {
        timestamp: Some(timestamp(h.stamp_ns)),
        parent_frame_id: MAP_FRAME.into(),
        child_frame_id: LASER_FRAME.into(),
        translation: Some(Vector3 {
            x: h.pose_x,
            y: h.pose_y,
            z: 0.0,
        }),
        rotation: Some(yaw_quaternion(h.pose_theta)),
    }
}

fn entity(id: String, lines: Vec<LinePrimitive>, metadata: Vec<KeyValuePair>) -> SceneEntity {
    SceneEntity {
        frame_id: MAP_FRAME.into(),
        id,
        metadata,
        lines,
        ..Default::default()
    }
}

fn line_list(points: Vec<Point3>, color: Color, thickness: f64) -> LinePrimitive {
    LinePrimitive {
        r#type: line_primitive::Type::LineList as i32,
        pose: Some(Pose {
            position: Some(Vector3::default()),
            orientation: Some(yaw_quaternion(0.0)),
        }),
        thickness,
        scale_invariant: false,
        points,
        color: Some(color),
        ..Default::default()
    }
}

/// The entity id of a map segment on `/segments`.
pub fn segment_entity_id(id: u64) -> String {
    format!("segment/{id}")
}

/// The entity id of a partition on `/labels`.
pub fn partition_entity_id(partition: u64) -> String {
    format!("partition/{partition:016x}")
}

/// Settled segments as one `foxglove.SceneUpdate`: an entity each, grey;
/// a retired segment's entity is deleted.
pub fn segments_update(segments: &[WireSegment]) -> SceneUpdate {
    let grey = color(render::Paint::Unlabelled.rgb());
    let mut update = SceneUpdate::default();
    for s in segments {
        let id = segment_entity_id(s.id);
        if s.flags & segment_flag::RETIRED != 0 {
            update.deletions.push(SceneEntityDeletion {
                r#type: scene_entity_deletion::Type::MatchingId as i32,
                id,
                ..Default::default()
            });
        } else {
            let line = line_list(vec![point(s.x1, s.y1), point(s.x2, s.y2)], grey, 0.03);
            update.entities.push(entity(id, vec![line], Vec::new()));
        }
    }
    update
}

/// One partition's core labels as a `foxglove.SceneEntity`: a line list per
/// label present, in the label's colour, and how many segments each has.
pub fn partition_entity(partition: u64, labels: &[WireLabel]) -> SceneEntity {
    let mut lines = Vec::new();
    let mut metadata = vec![KeyValuePair {
        key: "partition".into(),
        value: format!("{partition:016x}"),
    }];
    for label in Label::ALL {
        let points: Vec<Point3> = labels
            .iter()
            .filter(|l| feature_records::convert::label_from_wire(l.label) == Some(label))
            .flat_map(|l| [point(l.geom[0], l.geom[1]), point(l.geom[2], l.geom[3])])
            .collect();
        if points.is_empty() {
            continue;
        }
        metadata.push(KeyValuePair {
            key: label.as_str().into(),
            value: (points.len() / 2).to_string(),
        });
        let thickness = if label == Label::Door { 0.08 } else { 0.04 };
        lines.push(line_list(points, label_color(label), thickness));
    }
    entity(partition_entity_id(partition), lines, metadata)
}

/// The publisher thread: frames in, messages out; the frames it published.
fn publish(rx: Receiver<Frame>, ch: &Channels, listener: &Listener) -> u64 {
    // The latest entity of every partition, and the latest version of every
    // segment not retired, for clients that subscribe late.
    let mut partitions: BTreeMap<u64, SceneEntity> = BTreeMap::new();
    let mut segments: BTreeMap<u64, WireSegment> = BTreeMap::new();
    let mut published = 0u64;
    let resend = |partitions: &BTreeMap<u64, SceneEntity>,
                  segments: &BTreeMap<u64, WireSegment>,
                  published: &mut u64| {
        if listener.resend_labels.swap(false, Ordering::AcqRel) && !partitions.is_empty() {
            ch.labels.log(&SceneUpdate {
                deletions: Vec::new(),
                entities: partitions.values().cloned().collect(),
            });
            *published += 1;
        }
        if listener.resend_segments.swap(false, Ordering::AcqRel) && !segments.is_empty() {
            let all: Vec<WireSegment> = segments.values().copied().collect();
            ch.segments.log(&segments_update(&all));
            *published += 1;
        }
    };
    // Wakes at least every 100 ms so a late subscriber is served even
    // when no frame comes.
    loop {
        let frame = match rx.recv_timeout(std::time::Duration::from_millis(100)) {
            Ok(f) => Some(f),
            Err(crossbeam_channel::RecvTimeoutError::Timeout) => None,
            Err(crossbeam_channel::RecvTimeoutError::Disconnected) => break,
        };
        resend(&partitions, &segments, &mut published);
        match frame {
            None => {}
            Some(Frame::Scan(h, ranges)) => {
                if ch.scan.has_sinks() {
                    ch.scan.log(&laser_scan(&h, &ranges));
                }
                if ch.tf.has_sinks() {
                    ch.tf.log(&laser_transform(&h));
                }
                if ch.pose.has_sinks() {
                    let t = laser_transform(&h);
                    ch.pose.log(&PoseInFrame {
                        timestamp: t.timestamp,
                        frame_id: MAP_FRAME.into(),
                        pose: Some(Pose {
                            position: t.translation,
                            orientation: t.rotation,
                        }),
                    });
                }
                published += 1;
            }
            Some(Frame::Segments(s)) => {
                for w in &s {
                    match w.flags & segment_flag::RETIRED != 0 {
                        true => segments.remove(&w.id),
                        false => segments.insert(w.id, *w),
                    };
                }
                if ch.segments.has_sinks() {
                    ch.segments.log(&segments_update(&s));
                    published += 1;
                }
            }
            Some(Frame::Labels(partition, labels)) => {
                let e = partition_entity(partition, &labels);
                if ch.labels.has_sinks() {
                    ch.labels.log(&SceneUpdate {
                        deletions: Vec::new(),
                        entities: vec![e.clone()],
                    });
                    published += 1;
                }
                partitions.insert(partition, e);
            }
        }
    }
    published
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wire_label(segment: u64, label: Label, geom: [f64; 4]) -> WireLabel {
        WireLabel {
            segment,
            label: label as u8,
            flags: wire::label_flag::CORE,
            geom,
            ..Default::default()
        }
    }

    #[test]
    fn a_partition_is_a_line_list_per_label_in_the_label_s_colour() {
        let labels = [
            wire_label(1, Label::Door, [0.0, 0.0, 1.0, 0.0]),
            wire_label(2, Label::Wall, [1.0, 0.0, 1.0, 3.0]),
            wire_label(3, Label::Wall, [1.0, 3.0, 0.0, 3.0]),
        ];
        let e = partition_entity(7, &labels);
        assert_eq!(e.id, "partition/0000000000000007");
        assert_eq!(e.frame_id, "map");
        assert_eq!(e.lines.len(), 2);
        let door = &e.lines[0];
        assert_eq!(door.color, Some(label_color(Label::Door)));
        assert_eq!(door.points, vec![point(0.0, 0.0), point(1.0, 0.0)]);
        assert_eq!(door.r#type, line_primitive::Type::LineList as i32);
        assert_eq!(e.lines[1].points.len(), 4);
        assert!(e
            .metadata
            .iter()
            .any(|kv| kv.key == "wall" && kv.value == "2"));
    }

    #[test]
    fn a_retired_segment_is_deleted_and_a_settled_one_drawn() {
        let live = WireSegment {
            id: 4,
            x2: 2.0,
            ..Default::default()
        };
        let retired = WireSegment {
            id: 5,
            flags: segment_flag::RETIRED,
            ..Default::default()
        };
        let u = segments_update(&[live, retired]);
        assert_eq!(u.entities.len(), 1);
        assert_eq!(u.entities[0].id, "segment/4");
        assert_eq!(u.deletions.len(), 1);
        assert_eq!(u.deletions[0].id, "segment/5");
    }

    #[test]
    fn a_scan_and_its_pose_keep_the_geometry() {
        let h = ScanHeader {
            stamp_ns: 12_500_000_000,
            pose_x: 1.0,
            pose_y: 2.0,
            pose_theta: std::f64::consts::FRAC_PI_2,
            angle_min: -1.0,
            angle_increment: 0.5,
            ..Default::default()
        };
        let s = laser_scan(&h, &[1.0, 2.0, 3.0, 4.0, 5.0]);
        assert_eq!(s.end_angle, 1.0);
        assert_eq!(s.timestamp, Some(Timestamp::new(12, 500_000_000)));
        let t = laser_transform(&h);
        let q = t.rotation.unwrap();
        assert!((q.z - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-12);
        assert_eq!(t.translation.unwrap().y, 2.0);
    }

    #[test]
    fn nothing_is_built_without_a_client_and_labels_wait_for_one() {
        let mut view = LiveView::start("127.0.0.1:0").unwrap();
        assert_ne!(view.addr().port(), 0);
        let h = ScanHeader::default();
        for _ in 0..10 {
            view.scan(&h, &[1.0; 8]);
            view.segments(&[WireSegment::default()]);
        }
        view.labels(1, &[wire_label(1, Label::Door, [0.0; 4])]);
        let stats = view.finish();
        assert_eq!(stats.published, 0, "no client: nothing is sent");
        assert_eq!(stats.dropped, 0);
        assert_eq!(stats.clients, 0);
    }
}

//! The bad-input corpus: every case runs the `lintel` command a user would
//! run on a broken file and checks what the user relies on: a non-zero exit
//! (1 error, 2 usage, 3 completed with data loss), a message on stderr that
//! names the file, the place (line, byte offset, record, field) and the
//! problem, no panic, and no output left half-written.
//!
//! Fixtures are made here: MCAP files with `mcap::Writer` or the
//! `recordings` writer, text files in a temporary directory. Cases that
//! replay through the process graph (`lintel run`) need the service binaries
//! built next to `lintel` (`cargo build --release --workspace`).

mod common;

use std::collections::BTreeMap;
use std::io::Cursor;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use recordings::mcap_io::ros2::{self, Header, LaserScanMsg, PoseStampedMsg, Time};

// ---------------------------------------------------------------- running lintel

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn exe() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_lintel"))
}

struct Out {
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

impl Out {
    fn all(&self) -> String {
        format!(
            "exit {:?}\n--- stdout\n{}--- stderr\n{}",
            self.code, self.stdout, self.stderr
        )
    }
}

/// Address-space limit for the cases that must not allocate a gigabyte.
const SMALL_MEMORY: u64 = 768 << 20;

/// Runs lintel to its end (killed and failed after 90 s: a hang is a bug),
/// optionally with its address space limited to `memory_limit` bytes.
fn lintel_with(args: &[&str], memory_limit: Option<u64>) -> Out {
    let mut cmd = Command::new(exe());
    cmd.args(args).current_dir(root()).stdin(Stdio::null());
    if let Some(limit) = memory_limit {
        // SAFETY: only async-signal-safe setrlimit between fork and exec.
        unsafe {
            cmd.pre_exec(move || {
                let l = libc::rlimit {
                    rlim_cur: limit,
                    rlim_max: limit,
                };
                if libc::setrlimit(libc::RLIMIT_AS, &l) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
    }
    let o = common::output_within(&mut cmd, Duration::from_secs(90), Duration::from_secs(5));
    let status = o.status;
    let out = Out {
        code: status.code(),
        stdout: String::from_utf8_lossy(&o.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
    };
    if status.code().is_none() {
        use std::os::unix::process::ExitStatusExt;
        panic!(
            "lintel {args:?} was killed by signal {:?} (abort on allocation failure?)\n{}",
            status.signal(),
            out.all()
        );
    }
    out
}

fn lintel(args: &[&str]) -> Out {
    lintel_with(args, None)
}

/// `lintel run` of manifest `m`, its runs under `d`.
fn run_manifest(d: &Dir, m: &Path) -> Out {
    lintel(&["run", "-q", "--manifest", s(m), "--out", s(&d.path("runs"))])
}

fn no_panic(o: &Out) {
    assert!(
        !o.stderr.contains("panicked at")
            && !o.stdout.contains("panicked at")
            && o.code != Some(101),
        "lintel panicked:\n{}",
        o.all()
    );
}

/// Exit `code`, no panic, and stderr holds every one of `needles` (the
/// file, the place, the problem).
fn assert_fails(o: &Out, code: i32, needles: &[&str]) {
    no_panic(o);
    assert_eq!(o.code, Some(code), "exit code\n{}", o.all());
    for n in needles {
        assert!(o.stderr.contains(n), "stderr lacks `{n}`\n{}", o.all());
    }
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

// ---------------------------------------------------------------- MCAP fixtures

/// A raw MCAP written in memory with the mcap crate, so that any channel,
/// schema or payload can be put in.
struct Raw {
    w: mcap::Writer<Cursor<Vec<u8>>>,
    seq: u32,
}

impl Raw {
    fn unchunked() -> Self {
        Self::with(mcap::WriteOptions::new().use_chunks(false))
    }
    fn with(options: mcap::WriteOptions) -> Self {
        Self {
            w: options.create(Cursor::new(Vec::new())).unwrap(),
            seq: 0,
        }
    }
    fn channel(&mut self, topic: &str, schema: &str, def: &str, encoding: &str) -> u16 {
        let sid = self
            .w
            .add_schema(schema, "ros2msg", def.as_bytes())
            .unwrap();
        self.w
            .add_channel(sid, topic, encoding, &BTreeMap::new())
            .unwrap()
    }
    fn scan_channel(&mut self) -> u16 {
        self.channel("/scan", ros2::LASER_SCAN, &ros2::laser_scan_schema(), "cdr")
    }
    fn pose_channel(&mut self) -> u16 {
        self.channel(
            "/pose",
            ros2::POSE_STAMPED,
            &ros2::pose_stamped_schema(),
            "cdr",
        )
    }
    fn message(&mut self, channel_id: u16, t: u64, data: &[u8]) {
        self.seq += 1;
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.seq,
            log_time: t,
            publish_time: t,
        };
        self.w.write_to_known_channel(&header, data).unwrap();
    }
    fn finish(mut self) -> Vec<u8> {
        self.w.finish().unwrap();
        self.w.into_inner().into_inner()
    }
}

const SECOND: u64 = 1_000_000_000;

/// Ranges seen from the middle of a 4 m × 4 m room over 181 beams from -90°.
fn room_ranges() -> Vec<f32> {
    (0..181)
        .map(|i| {
            let a = (-90.0f64 + i as f64).to_radians();
            (2.0 / a.cos().abs().max(a.sin().abs())) as f32
        })
        .collect()
}

fn scan_payload(t: u64, ranges: Vec<f32>, angle_increment: f32) -> Vec<u8> {
    let msg = LaserScanMsg {
        header: Header {
            stamp: Time::from_ns(t).unwrap(),
            frame_id: "laser".into(),
        },
        angle_min: -std::f32::consts::FRAC_PI_2,
        angle_max: std::f32::consts::FRAC_PI_2,
        angle_increment,
        time_increment: 0.0,
        scan_time: 0.0,
        range_min: 0.01,
        range_max: 30.0,
        ranges,
        intensities: vec![],
    };
    ros2::to_cdr(&msg, 1024).unwrap()
}

fn pose_payload(t: u64, x: f64, y: f64, yaw: f64) -> Vec<u8> {
    let msg = PoseStampedMsg {
        header: Header {
            stamp: Time::from_ns(t).unwrap(),
            frame_id: "map".into(),
        },
        pose: ros2::Pose {
            position: ros2::Vector3 { x, y, z: 0.0 },
            orientation: ros2::Quaternion::from_yaw(yaw),
        },
    };
    ros2::to_cdr(&msg, 128).unwrap()
}

const ONE_DEGREE: f32 = std::f32::consts::PI / 180.0;

/// `n` good scans of the room (pose then scan, 0.1 s apart); `edit(i)` may
/// replace the scan payload or the pose payload of scan `i`.
fn room_recording(
    raw: &mut Raw,
    n: u64,
    mut edit: impl FnMut(u64, &mut Vec<u8>, &mut Vec<u8>, &mut u64),
) {
    let (sid, pid) = (raw.scan_channel(), raw.pose_channel());
    for i in 0..n {
        let mut t = SECOND + i * SECOND / 10;
        let mut pose = pose_payload(t, 0.0, 0.0, 0.0);
        let mut scan = scan_payload(t, room_ranges(), ONE_DEGREE);
        edit(i, &mut scan, &mut pose, &mut t);
        raw.message(pid, t, &pose);
        raw.message(sid, t, &scan);
    }
}

fn good_room_mcap(n: u64) -> Vec<u8> {
    let mut raw = Raw::unchunked();
    room_recording(&mut raw, n, |_, _, _, _| {});
    raw.finish()
}

/// File offset of the first top-level record with `opcode`.
fn find_record(bytes: &[u8], opcode: u8) -> usize {
    let mut pos = 8;
    loop {
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap()) as usize;
        if bytes[pos] == opcode {
            return pos;
        }
        pos += 9 + len;
    }
}

const OP_MESSAGE: u8 = 0x05;
const OP_CHUNK: u8 = 0x06;
const OP_DATA_END: u8 = 0x0F;

struct Dir(tempfile::TempDir);

impl Dir {
    fn new() -> Self {
        Dir(tempfile::tempdir().unwrap())
    }
    fn file(&self, name: &str, bytes: impl AsRef<[u8]>) -> PathBuf {
        let p = self.0.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    }
    fn path(&self, name: &str) -> PathBuf {
        self.0.path().join(name)
    }
}

/// Every file under `dir`, relative, sorted.
fn listing(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .map(|r| {
            r.map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

// ---------------------------------------------------------------- MCAP: lintel info

#[test]
fn mcap_empty_file() {
    let d = Dir::new();
    let f = d.file("empty.mcap", b"");
    let o = lintel(&["info", s(&f)]);
    assert_fails(&o, 1, &["empty.mcap", "not an MCAP file", "empty"]);
}

#[test]
fn mcap_not_an_mcap() {
    let d = Dir::new();
    let f = d.file("text.mcap", b"FLASER 3 1 2 3 0 0 0 0 0 0 1.0\n");
    let o = lintel(&["info", s(&f)]);
    assert_fails(&o, 1, &["text.mcap", "not an MCAP file", "magic"]);
    let o = lintel(&["segment", s(&f), "--out", s(&d.path("out"))]);
    assert_fails(&o, 1, &["text.mcap", "not an MCAP file"]);
}

#[test]
fn mcap_truncated_inside_the_magic() {
    let d = Dir::new();
    let f = d.file("cut.mcap", &good_room_mcap(2)[..5]);
    let o = lintel(&["info", s(&f)]);
    assert_fails(
        &o,
        1,
        &["cut.mcap", "truncated MCAP at byte offset 5", "magic"],
    );
}

#[test]
fn mcap_truncated_mid_record_info() {
    let bytes = good_room_mcap(10);
    let at = find_record(&bytes, OP_MESSAGE);
    let cut = at + 30;
    let d = Dir::new();
    let f = d.file("cut.mcap", &bytes[..cut]);
    let o = lintel(&["info", s(&f)]);
    assert_fails(
        &o,
        1,
        &[
            "cut.mcap",
            &format!("truncated MCAP at byte offset {at}"),
            "message record needs",
        ],
    );
}

#[test]
fn mcap_truncated_segment_keeps_the_good_prefix() {
    // Cut in the middle of the 8th scan: the 7 before it are segmented, the
    // run completes with data loss (exit 3) and says where the file ends.
    let bytes = good_room_mcap(12);
    let mut pos = find_record(&bytes, OP_MESSAGE);
    for _ in 0..15 {
        pos += 9 + u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap()) as usize;
    }
    let cut = pos + 40;
    let d = Dir::new();
    let f = d.file("cut.mcap", &bytes[..cut]);
    let out = d.path("out");
    let o = lintel(&["segment", s(&f), "--out", s(&out)]);
    assert_fails(
        &o,
        3,
        &["cut.mcap", &format!("byte offset {pos}"), "truncated"],
    );
    let labels: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("labels.json")).unwrap()).unwrap();
    assert!(
        !labels["segments"].as_array().unwrap().is_empty(),
        "the good prefix was segmented"
    );
    assert!(o.stdout.contains(" 7 "), "7 scans read: {}", o.stdout);
}

#[test]
fn mcap_summary_cut_after_data_end() {
    let bytes = good_room_mcap(3);
    let at = find_record(&bytes, OP_DATA_END);
    let d = Dir::new();
    let f = d.file("nosummary.mcap", &bytes[..at + 9 + 4 + 10]);
    let o = lintel(&["info", s(&f)]);
    assert_fails(&o, 1, &["nosummary.mcap", "summary section cut"]);
}

#[test]
fn mcap_corrupt_chunk_crc() {
    // Two chunks; a byte of the first one's records is flipped: its CRC
    // fails, the second chunk is still read.
    let mut raw = Raw::with(
        mcap::WriteOptions::new()
            .compression(None)
            .chunk_size(Some(4000)),
    );
    room_recording(&mut raw, 12, |_, _, _, _| {});
    let mut bytes = raw.finish();
    let at = find_record(&bytes, OP_CHUNK);
    bytes[at + 200] ^= 0x5a;
    let d = Dir::new();
    let f = d.file("crc.mcap", &bytes);
    let out = d.path("out");
    let o = lintel(&["segment", s(&f), "--out", s(&out)]);
    assert_fails(
        &o,
        3,
        &[
            "crc.mcap",
            &format!("corrupt MCAP at byte offset {at}"),
            "CRC",
        ],
    );
    assert!(out.join("labels.json").is_file());
}

#[test]
fn mcap_corrupt_zstd_chunk() {
    let mut raw = Raw::with(
        mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(4000)),
    );
    room_recording(&mut raw, 12, |_, _, _, _| {});
    let mut bytes = raw.finish();
    let at = find_record(&bytes, OP_CHUNK);
    // Inside the compressed records (after the chunk header fields).
    for b in &mut bytes[at + 80..at + 120] {
        *b = !*b;
    }
    let d = Dir::new();
    let f = d.file("zstd.mcap", &bytes);
    let o = lintel(&["segment", s(&f), "--out", s(&d.path("out"))]);
    assert_fails(
        &o,
        3,
        &["zstd.mcap", &format!("corrupt MCAP at byte offset {at}")],
    );
}

/// File offset of the `k`-th (0-based) top-level record with `opcode`.
fn find_nth_record(bytes: &[u8], opcode: u8, k: usize) -> usize {
    let mut pos = find_record(bytes, opcode);
    let mut seen = 0;
    loop {
        if bytes[pos] == opcode {
            if seen == k {
                return pos;
            }
            seen += 1;
        }
        pos += 9 + u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap()) as usize;
    }
}

#[test]
fn mcap_record_claiming_one_gigabyte() {
    // The 5th message record's length field says 1 GiB: an error naming the
    // offset, under an address-space limit well below 1 GiB. Without a
    // statistics record `lintel info` has to read the data section (with an
    // intact summary it reads only that, as `mcap info` does).
    let mut raw = Raw::with(
        mcap::WriteOptions::new()
            .use_chunks(false)
            .emit_statistics(false),
    );
    room_recording(&mut raw, 6, |_, _, _, _| {});
    let bytes = raw.finish();
    let at = find_nth_record(&bytes, OP_MESSAGE, 4);
    let mut bad = bytes.clone();
    bad[at + 1..at + 9].copy_from_slice(&(1u64 << 30).to_le_bytes());
    let d = Dir::new();
    let good = d.file("good.mcap", &bytes);
    let f = d.file("huge.mcap", &bad);
    // The limit itself lets lintel work on a good file.
    let o = lintel_with(&["info", s(&good)], Some(SMALL_MEMORY));
    assert_eq!(o.code, Some(0), "{}", o.all());
    let o = lintel_with(
        &["segment", s(&good), "--out", s(&d.path("good"))],
        Some(SMALL_MEMORY),
    );
    assert_eq!(o.code, Some(0), "{}", o.all());

    let o = lintel_with(&["info", s(&f)], Some(SMALL_MEMORY));
    assert_fails(
        &o,
        1,
        &[
            "huge.mcap",
            &format!("truncated MCAP at byte offset {at}"),
            "message record needs 1073741833 bytes",
        ],
    );
    // The two scans before it are segmented: completed with data loss.
    let o = lintel_with(
        &["segment", s(&f), "--out", s(&d.path("out"))],
        Some(SMALL_MEMORY),
    );
    assert_fails(
        &o,
        3,
        &["huge.mcap", &format!("byte offset {at}"), "1073741833"],
    );
    assert!(o.stdout.contains(" 2 "), "2 scans read: {}", o.stdout);
}

#[test]
fn mcap_chunk_claiming_one_gigabyte_uncompressed() {
    let mut raw = Raw::with(mcap::WriteOptions::new().compression(Some(mcap::Compression::Zstd)));
    room_recording(&mut raw, 4, |_, _, _, _| {});
    let mut bytes = raw.finish();
    let at = find_record(&bytes, OP_CHUNK);
    // uncompressed_size: after opcode, length, start and end times.
    bytes[at + 9 + 16..at + 9 + 24].copy_from_slice(&(1u64 << 30).to_le_bytes());
    let d = Dir::new();
    let f = d.file("bigchunk.mcap", &bytes);
    let o = lintel_with(
        &["segment", s(&f), "--out", s(&d.path("out"))],
        Some(SMALL_MEMORY),
    );
    assert_fails(
        &o,
        1,
        &["bigchunk.mcap", &format!("byte offset {at}"), "1073741824"],
    );
}

#[test]
fn cdr_array_length_claiming_one_gigabyte() {
    // A LaserScan whose `ranges` length says 2^30 floats, with 3 present.
    let mut payload = scan_payload(SECOND, vec![1.0, 2.0, 3.0], ONE_DEGREE);
    let len_at = payload.len() - 4 - 12 - 4;
    assert_eq!(&payload[len_at..len_at + 4], &3u32.to_le_bytes());
    payload[len_at..len_at + 4].copy_from_slice(&(1u32 << 30).to_le_bytes());
    let mut raw = Raw::unchunked();
    let (sid, pid) = (raw.scan_channel(), raw.pose_channel());
    raw.message(pid, SECOND, &pose_payload(SECOND, 0.0, 0.0, 0.0));
    raw.message(sid, SECOND, &payload);
    let d = Dir::new();
    let f = d.file("cdr.mcap", raw.finish());
    let o = lintel_with(
        &["segment", s(&f), "--out", s(&d.path("out"))],
        Some(SMALL_MEMORY),
    );
    assert_fails(
        &o,
        1,
        &["cdr.mcap", "topic `/scan` message #0", "cannot decode"],
    );
}

// ---------------------------------------------------------------- MCAP: contents

#[test]
fn mcap_wrong_schema_on_the_scan_topic() {
    let mut raw = Raw::unchunked();
    let sid = raw.channel("/scan", "std_msgs/msg/String", "string data\n", "cdr");
    let pid = raw.pose_channel();
    raw.message(pid, SECOND, &pose_payload(SECOND, 0.0, 0.0, 0.0));
    raw.message(sid, SECOND, b"\x00\x01\x00\x00\x03\x00\x00\x00hi\x00");
    let d = Dir::new();
    let f = d.file("schema.mcap", raw.finish());
    let o = lintel(&["segment", s(&f), "--out", s(&d.path("out"))]);
    assert_fails(
        &o,
        1,
        &[
            "schema.mcap",
            "topic `/scan`",
            "std_msgs/msg/String",
            "sensor_msgs/msg/LaserScan",
        ],
    );
}

#[test]
fn mcap_json_encoding_on_the_pose_topic() {
    let mut raw = Raw::unchunked();
    let sid = raw.scan_channel();
    let pid = raw.channel(
        "/pose",
        ros2::POSE_STAMPED,
        &ros2::pose_stamped_schema(),
        "json",
    );
    raw.message(pid, SECOND, b"{}");
    raw.message(
        sid,
        SECOND,
        &scan_payload(SECOND, room_ranges(), ONE_DEGREE),
    );
    let d = Dir::new();
    let f = d.file("enc.mcap", raw.finish());
    let o = lintel(&["segment", s(&f), "--out", s(&d.path("out"))]);
    assert_fails(&o, 1, &["enc.mcap", "topic `/pose`", "encoding `json`"]);
}

#[test]
fn mcap_undecodable_scan_payload() {
    let mut raw = Raw::unchunked();
    room_recording(&mut raw, 6, |i, scan, _, _| {
        if i == 2 {
            scan.truncate(20);
        }
    });
    let d = Dir::new();
    let f = d.file("garbled.mcap", raw.finish());
    let o = lintel(&["segment", s(&f), "--out", s(&d.path("out"))]);
    assert_fails(
        &o,
        3,
        &["garbled.mcap", "topic `/scan` message #2", "cannot decode"],
    );
}

#[test]
fn mcap_message_on_an_unknown_channel() {
    let bytes = good_room_mcap(4);
    let at = find_record(&bytes, OP_MESSAGE);
    let mut bad = bytes.clone();
    bad[at + 9..at + 11].copy_from_slice(&77u16.to_le_bytes());
    let d = Dir::new();
    let f = d.file("chan.mcap", &bad);
    let o = lintel(&["segment", s(&f), "--out", s(&d.path("out"))]);
    assert_fails(
        &o,
        3,
        &[
            "chan.mcap",
            &format!("byte offset {at}"),
            "unknown channel 77",
        ],
    );
}

#[test]
fn scans_with_nan_inf_and_negative_ranges_are_skipped_readings() {
    // REP 117: NaN and ±inf ranges are "no return", negative ones are below
    // range_min. They are readings to skip, not a broken file: the map is
    // made from the valid beams and holds only finite coordinates.
    let mut raw = Raw::unchunked();
    room_recording(&mut raw, 8, |i, scan, _, _| {
        let mut r = room_ranges();
        for (k, x) in r.iter_mut().enumerate() {
            match (k + i as usize) % 7 {
                0 => *x = f32::NAN,
                1 => *x = f32::INFINITY,
                2 => *x = -1.5,
                3 => *x = f32::NEG_INFINITY,
                _ => {}
            }
        }
        *scan = scan_payload(SECOND + i * SECOND / 10, r, ONE_DEGREE);
    });
    let d = Dir::new();
    let f = d.file("ranges.mcap", raw.finish());
    let out = d.path("out");
    let o = lintel(&["segment", s(&f), "--out", s(&out)]);
    no_panic(&o);
    assert_eq!(o.code, Some(0), "{}", o.all());
    let text = std::fs::read_to_string(out.join("labels.json")).unwrap();
    let labels: serde_json::Value = serde_json::from_str(&text).unwrap();
    let segs = labels["segments"].as_array().unwrap();
    assert!(!segs.is_empty(), "the valid beams make a map");
    for sg in segs {
        for k in ["x1", "y1", "x2", "y2"] {
            assert!(sg[k].as_f64().is_some_and(f64::is_finite), "{sg}");
        }
    }

    // Every beam invalid: nothing to map, and lintel says so.
    let mut raw = Raw::unchunked();
    room_recording(&mut raw, 3, |i, scan, _, _| {
        let r = vec![f32::NAN, f32::INFINITY, -2.0, 0.0, f32::NEG_INFINITY];
        *scan = scan_payload(SECOND + i * SECOND / 10, r, ONE_DEGREE);
    });
    let f = d.file("allbad.mcap", raw.finish());
    let out = d.path("out2");
    let o = lintel(&["segment", s(&f), "--out", s(&out)]);
    no_panic(&o);
    assert!(o.stderr.contains("3 empty scans"), "{}", o.all());
}

#[test]
fn scan_with_zero_beams() {
    let mut raw = Raw::unchunked();
    room_recording(&mut raw, 6, |i, scan, _, _| {
        if i == 3 {
            *scan = scan_payload(SECOND + 3 * SECOND / 10, vec![], ONE_DEGREE);
        }
    });
    let d = Dir::new();
    let f = d.file("zero.mcap", raw.finish());
    let o = lintel(&["segment", s(&f), "--out", s(&d.path("out"))]);
    assert_fails(
        &o,
        3,
        &["zero.mcap", "topic `/scan` message #3", "no beams"],
    );
}

#[test]
fn scan_with_zero_or_nan_angle_increment() {
    let mut raw = Raw::unchunked();
    room_recording(&mut raw, 6, |i, scan, _, _| {
        let t = SECOND + i * SECOND / 10;
        match i {
            1 => *scan = scan_payload(t, room_ranges(), 0.0),
            4 => *scan = scan_payload(t, room_ranges(), f32::NAN),
            _ => {}
        }
    });
    let d = Dir::new();
    let f = d.file("inc.mcap", raw.finish());
    let o = lintel(&["segment", s(&f), "--out", s(&d.path("out"))]);
    assert_fails(
        &o,
        3,
        &[
            "inc.mcap",
            "message #1",
            "angle_increment is 0",
            "message #4",
            "angle_increment is NaN",
        ],
    );
}

/// Issue 20, defect 10: these passed without a word.
#[test]
fn scan_with_an_absurd_angle_increment_or_a_nan_range_max() {
    let mut raw = Raw::unchunked();
    room_recording(&mut raw, 8, |i, scan, _, _| {
        let t = SECOND + i * SECOND / 10;
        match i {
            1 => *scan = scan_payload(t, room_ranges(), 1e-30),
            3 => *scan = scan_payload(t, room_ranges(), 1e30),
            5 => {
                let mut msg: LaserScanMsg = ros2::from_cdr(scan).unwrap();
                msg.range_max = f32::NAN;
                *scan = ros2::to_cdr(&msg, 1024).unwrap();
            }
            _ => {}
        }
    });
    let d = Dir::new();
    let f = d.file("geometry.mcap", raw.finish());
    let o = lintel(&["segment", s(&f), "--out", s(&d.path("out"))]);
    assert_fails(
        &o,
        3,
        &[
            "geometry.mcap",
            "message #1",
            "angle_increment is 0.000000000000000000000000000001 rad, finer than",
            "message #3",
            "more than a full turn",
            "message #5",
            "range_max NaN: a range limit is NaN",
        ],
    );
    common::require_service_binaries();
    let o = lintel(&[
        "run",
        "-q",
        "--recording",
        s(&f),
        "--out",
        s(&d.path("runs")),
    ]);
    assert_fails(&o, 3, &["geometry.mcap", "message #1", "angle_increment"]);
}

#[test]
fn pose_with_a_zero_quaternion() {
    let mut raw = Raw::unchunked();
    room_recording(&mut raw, 6, |i, _, pose, _| {
        if i == 2 {
            let mut msg: PoseStampedMsg = ros2::from_cdr(pose).unwrap();
            msg.pose.orientation = ros2::Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 0.0,
            };
            *pose = ros2::to_cdr(&msg, 128).unwrap();
        }
    });
    let d = Dir::new();
    let f = d.file("zeroq.mcap", raw.finish());
    let o = lintel(&["segment", s(&f), "--out", s(&d.path("out"))]);
    assert_fails(
        &o,
        3,
        &[
            "zeroq.mcap",
            "topic `/pose` message #2",
            "orientation (0, 0, 0, 0) has squared norm 0, not 1",
        ],
    );
}

#[test]
fn pose_with_nan() {
    let mut raw = Raw::unchunked();
    room_recording(&mut raw, 6, |i, _, pose, t| {
        if i == 2 {
            *pose = pose_payload(*t, f64::NAN, 0.0, 0.0);
        }
    });
    let d = Dir::new();
    let f = d.file("nanpose.mcap", raw.finish());
    let o = lintel(&["segment", s(&f), "--out", s(&d.path("out"))]);
    assert_fails(
        &o,
        3,
        &[
            "nanpose.mcap",
            "topic `/pose` message #2",
            "pose is not finite",
        ],
    );
}

#[test]
fn scans_without_any_pose() {
    let mut raw = Raw::unchunked();
    let sid = raw.scan_channel();
    for i in 0..3 {
        let t = SECOND + i * SECOND;
        raw.message(sid, t, &scan_payload(t, room_ranges(), ONE_DEGREE));
    }
    let d = Dir::new();
    let f = d.file("nopose.mcap", raw.finish());
    let o = lintel(&["segment", s(&f), "--out", s(&d.path("out"))]);
    assert_fails(&o, 1, &["nopose.mcap", "3 scan(s) on `/scan` but no pose"]);
}

#[test]
fn timestamps_going_backwards() {
    // Scans are used in file order; lintel warns how many went back in time.
    let mut raw = Raw::unchunked();
    room_recording(&mut raw, 8, |i, _, _, t| {
        if i == 5 || i == 6 {
            *t -= SECOND / 2;
        }
    });
    let d = Dir::new();
    let f = d.file("back.mcap", raw.finish());
    let o = lintel(&["segment", s(&f), "--out", s(&d.path("out"))]);
    no_panic(&o);
    assert_eq!(o.code, Some(0), "{}", o.all());
    assert!(
        o.stderr.contains("back.mcap")
            && o.stderr
                .contains("1 scan(s) with a log time before the previous scan"),
        "{}",
        o.all()
    );
}

/// The counters of node `node` in the newest run under `runs`.
fn run_stats(runs: &Path, node: &str) -> serde_json::Value {
    let p = runs.join("latest").join(format!("{node}.stats.json"));
    serde_json::from_slice(&std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display())))
        .unwrap()
}

/// Issue 20, defect 4: `lintel run` kept only the scans stamped at or after
/// the first one (350 of 700 after a clock reset, 1 of 700 when every stamp
/// goes back), with exit 0 and no word. Now every scan is replayed in log
/// order, with one warning and a counter.
#[test]
fn run_replays_every_scan_when_stamps_go_backwards() {
    common::require_service_binaries();
    for (name, back, stamp) in [
        (
            "reset.mcap",
            1,
            (|i: u64| SECOND + (i % 350) * SECOND / 10) as fn(u64) -> u64,
        ),
        (
            "reversed.mcap",
            699,
            (|i: u64| SECOND + (700 - i) * SECOND / 10) as fn(u64) -> u64,
        ),
    ] {
        let mut raw = Raw::unchunked();
        room_recording(&mut raw, 700, |i, scan, pose, t| {
            // Log time and header stamp alike.
            *t = stamp(i);
            *scan = scan_payload(*t, room_ranges(), ONE_DEGREE);
            *pose = pose_payload(*t, 0.0, 0.0, 0.0);
        });
        let d = Dir::new();
        let f = d.file(name, raw.finish());
        let runs = d.path("runs");
        let o = lintel(&["run", "-q", "--recording", s(&f), "--out", s(&runs)]);
        no_panic(&o);
        assert_eq!(o.code, Some(0), "{}", o.all());
        assert!(
            o.stderr.contains(&format!(
                "{name}: {back} scan(s) with a time before the previous scan's: replayed in log order"
            )),
            "{}",
            o.all()
        );
        assert_eq!(
            o.stderr.matches("before the previous scan's").count(),
            1,
            "warned once\n{}",
            o.all()
        );
        let reader = run_stats(&runs, "scan-reader");
        assert_eq!(reader["counters"]["scans"], 700, "{reader}");
        assert_eq!(reader["counters"]["backward_scan_times"], back, "{reader}");
        let seg = run_stats(&runs, "segmenter");
        assert_eq!(
            seg["inputs"]["scans"]["items"].as_u64().map(|_| ()),
            Some(()),
            "{seg}"
        );
        assert_eq!(seg["inputs"]["scans"]["batches"], 700, "{seg}");
    }
}

#[test]
fn mcap_segment_to_an_existing_output_on_error_leaves_it_intact() {
    let d = Dir::new();
    let out = d.path("out");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("labels.json"), b"{\"segments\": []}").unwrap();
    let f = d.file(
        "bad.mcap",
        b"\x89MCAP0\r\n\x05\xff\xff\xff\xff\xff\xff\xff\x7f",
    );
    let o = lintel(&["segment", s(&f), "--out", s(&out)]);
    assert_fails(&o, 1, &["bad.mcap", "byte offset 8"]);
    assert_eq!(
        std::fs::read(out.join("labels.json")).unwrap(),
        b"{\"segments\": []}"
    );
    assert_eq!(listing(&out), vec!["labels.json"]);
}

#[test]
fn run_with_a_recording_that_is_not_mcap() {
    common::require_service_binaries();
    let d = Dir::new();
    let f = d.file("junk.mcap", b"definitely not a recording");
    let o = lintel(&[
        "run",
        "-q",
        "--recording",
        s(&f),
        "--out",
        s(&d.path("runs")),
    ]);
    assert_fails(&o, 1, &["junk.mcap", "not an MCAP file"]);
}

// ---------------------------------------------------------------- rosbag2 bags (issue 22)

/// A rosbag2 folder `name` listing `files` (written with their bytes).
fn bag_folder(d: &Dir, name: &str, storage: &str, files: &[(&str, &[u8])]) -> PathBuf {
    let folder = d.path(name);
    std::fs::create_dir_all(&folder).unwrap();
    let mut listed = String::new();
    for (file, bytes) in files {
        std::fs::write(folder.join(file), bytes).unwrap();
        listed.push_str(&format!("    - {file}\n"));
    }
    std::fs::write(
        folder.join("metadata.yaml"),
        format!("rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: {storage}\n  relative_file_paths:\n{listed}"),
    )
    .unwrap();
    folder
}

#[test]
fn bag_split_with_a_listed_file_missing() {
    let d = Dir::new();
    let good = good_room_mcap(3);
    let bag = bag_folder(&d, "split", "mcap", &[("split_0.mcap", &good)]);
    let yaml = std::fs::read_to_string(bag.join("metadata.yaml")).unwrap();
    std::fs::write(
        bag.join("metadata.yaml"),
        format!("{yaml}    - split_1.mcap\n"),
    )
    .unwrap();
    for cmd in [
        &["info", s(&bag)][..],
        &["segment", s(&bag), "--out", s(&d.path("out"))],
    ] {
        let o = lintel(cmd);
        assert_fails(
            &o,
            1,
            &["metadata.yaml", "`split_1.mcap` is not in the folder"],
        );
    }
}

#[test]
fn bag_split_with_a_file_that_is_not_mcap() {
    let d = Dir::new();
    let good = good_room_mcap(3);
    let bag = bag_folder(
        &d,
        "split",
        "mcap",
        &[("split_0.mcap", &good), ("split_1.mcap", b"not an mcap")],
    );
    let o = lintel(&["info", s(&bag)]);
    assert_fails(&o, 1, &["split_1.mcap", "not an MCAP file"]);
    let o = lintel(&["segment", s(&bag), "--out", s(&d.path("out"))]);
    assert_fails(&o, 1, &["split_1.mcap", "not an MCAP file"]);
}

#[test]
fn db3_that_is_not_sqlite() {
    let d = Dir::new();
    let f = d.file("text.db3", "FLASER 3 1 2 3 0 0 0 0 0 0 1.0\n".repeat(40));
    let o = lintel(&["info", s(&f)]);
    assert_fails(
        &o,
        1,
        &["text.db3", "sqlite3 bag", "not an SQLite database"],
    );
    let o = lintel(&["segment", s(&f), "--out", s(&d.path("out"))]);
    assert_fails(&o, 1, &["text.db3", "not an SQLite database"]);
    assert!(listing(&d.path("out")).is_empty());
    // The same file in a sqlite3 bag folder.
    let bytes = std::fs::read(&f).unwrap();
    let bag = bag_folder(&d, "bag", "sqlite3", &[("bag_0.db3", &bytes)]);
    let o = lintel(&["info", s(&bag)]);
    assert_fails(&o, 1, &["bag_0.db3", "not an SQLite database"]);
}

#[test]
fn db3_without_the_messages_table() {
    let d = Dir::new();
    let f = d.path("topics_only.db3");
    rusqlite::Connection::open(&f)
        .unwrap()
        .execute_batch("CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT, type TEXT, serialization_format TEXT, offered_qos_profiles TEXT);")
        .unwrap();
    let o = lintel(&["info", s(&f)]);
    assert_fails(&o, 1, &["topics_only.db3", "no `messages` table"]);
    let o = lintel(&["segment", s(&f), "--out", s(&d.path("out"))]);
    assert_fails(&o, 1, &["topics_only.db3", "no `messages` table"]);
}

#[test]
fn run_with_a_db3_that_is_not_sqlite() {
    common::require_service_binaries();
    let d = Dir::new();
    let f = d.file("junk.db3", b"definitely not a recording");
    let o = lintel(&[
        "run",
        "-q",
        "--recording",
        s(&f),
        "--out",
        s(&d.path("runs")),
    ]);
    assert_fails(&o, 1, &["junk.db3", "not an SQLite database"]);
}

/// A rosbag2 sqlite3 file of `n` room scans (pose then scan, 0.1 s apart),
/// as the recorder writes it (with the timestamp index); `edit(i)` may
/// replace the scan's `data` value of scan `i` (any SQL value).
fn room_db3(path: &Path, n: u64, mut edit: impl FnMut(u64) -> Option<rusqlite::types::Value>) {
    let conn = rusqlite::Connection::open(path).unwrap();
    conn.execute_batch(
        "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);
         CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, timestamp INTEGER NOT NULL, data BLOB);
         CREATE INDEX timestamp_idx ON messages (timestamp ASC);",
    )
    .unwrap();
    conn.execute(
        "INSERT INTO topics VALUES (1, '/scan', ?1, 'cdr', ''), (2, '/pose', ?2, 'cdr', '')",
        rusqlite::params![ros2::LASER_SCAN, ros2::POSE_STAMPED],
    )
    .unwrap();
    let tx = conn.unchecked_transaction().unwrap();
    for i in 0..n {
        let t = SECOND + i * SECOND / 10;
        let scan = edit(i).unwrap_or(rusqlite::types::Value::Blob(scan_payload(
            t,
            room_ranges(),
            ONE_DEGREE,
        )));
        tx.execute(
            "INSERT INTO messages(topic_id, timestamp, data) VALUES (2, ?1, ?2)",
            rusqlite::params![t as i64, pose_payload(t, 0.0, 0.0, 0.0)],
        )
        .unwrap();
        tx.execute(
            "INSERT INTO messages(topic_id, timestamp, data) VALUES (1, ?1, ?2)",
            rusqlite::params![t as i64, scan],
        )
        .unwrap();
    }
    tx.commit().unwrap();
}

/// The scans `lintel segment` read (its table's `scans` column).
fn segmented_scans(o: &Out) -> u64 {
    let line = o.stdout.lines().nth(1).unwrap_or_default();
    line.split_whitespace()
        .nth(1)
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no scan count in\n{}", o.all()))
}

#[test]
fn db3_truncated_mid_file_keeps_the_messages_before() {
    // Cut at 60 %: the messages in the pages kept are read, then the file
    // ends in the middle of the table; exit 3 (data loss), the place named.
    let d = Dir::new();
    let whole = d.path("whole.db3");
    room_db3(&whole, 60, |_| None);
    let bytes = std::fs::read(&whole).unwrap();
    let f = d.file("cut.db3", &bytes[..bytes.len() * 6 / 10]);
    let out = d.path("out");
    let o = lintel(&["segment", s(&f), "--out", s(&out)]);
    assert_fails(
        &o,
        3,
        &[
            "cut.db3",
            "damaged sqlite3 bag after message #",
            "timestamp",
            "malformed",
        ],
    );
    let read = segmented_scans(&o);
    assert!(
        read > 5 && read < 60,
        "the scans before the cut: {read}\n{}",
        o.all()
    );
    let labels: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("labels.json")).unwrap()).unwrap();
    assert!(!labels["segments"].as_array().unwrap().is_empty());
    // The whole file reads clean (the control).
    let o = lintel(&["segment", s(&whole), "--out", s(&d.path("out_whole"))]);
    assert_eq!(o.code, Some(0), "{}", o.all());
    assert_eq!(segmented_scans(&o), 60);
}

#[test]
fn db3_with_a_corrupt_page_mid_file_keeps_the_messages_before() {
    let d = Dir::new();
    let whole = d.path("whole.db3");
    room_db3(&whole, 60, |_| None);
    let mut bytes = std::fs::read(&whole).unwrap();
    let page = u16::from_be_bytes([bytes[16], bytes[17]]) as usize;
    let pages = bytes.len() / page;
    // A page past the middle overwritten with garbage (its b-tree header too).
    let at = pages * 2 / 3 * page;
    bytes[at..at + page].fill(0xA5);
    let f = d.file("corrupt.db3", &bytes);
    let o = lintel(&["segment", s(&f), "--out", s(&d.path("out"))]);
    assert_fails(
        &o,
        3,
        &[
            "corrupt.db3",
            "damaged sqlite3 bag",
            "after message #",
            "malformed",
        ],
    );
    let read = segmented_scans(&o);
    assert!(
        read > 5 && read < 60,
        "the scans before the bad page: {read}\n{}",
        o.all()
    );
}

#[test]
fn db3_row_with_a_garbage_cdr_blob_or_a_data_that_is_not_a_blob() {
    use rusqlite::types::Value;
    let d = Dir::new();
    let f = d.path("garbage.db3");
    room_db3(&f, 8, |i| match i {
        3 => Some(Value::Blob(
            b"\x00\x01\x00\x00garbage, not a LaserScan".to_vec(),
        )),
        5 => Some(Value::Text("a text".into())),
        _ => None,
    });
    let o = lintel(&["segment", s(&f), "--out", s(&d.path("out"))]);
    assert_fails(
        &o,
        3,
        &[
            "garbage.db3",
            "topic `/scan` message #3 (log time 1300000000 ns): cannot decode",
            "topic `/scan` message #5",
            "column `data` is not a blob",
        ],
    );
    // The other six scans were used.
    assert_eq!(segmented_scans(&o), 6, "{}", o.all());
}

#[test]
fn run_with_a_truncated_db3_completes_with_data_loss() {
    common::require_service_binaries();
    let d = Dir::new();
    let whole = d.path("whole.db3");
    room_db3(&whole, 60, |_| None);
    let bytes = std::fs::read(&whole).unwrap();
    let bag = bag_folder(
        &d,
        "bag",
        "sqlite3",
        &[("bag_0.db3", &bytes[..bytes.len() * 6 / 10])],
    );
    let runs = d.path("runs");
    let o = lintel(&["run", "-q", "--recording", s(&bag), "--out", s(&runs)]);
    assert_fails(&o, 3, &["bag_0.db3", "damaged sqlite3 bag after message #"]);
    let stats: serde_json::Value =
        serde_json::from_slice(&std::fs::read(runs.join("latest/scan-reader.stats.json")).unwrap())
            .unwrap();
    let sent = stats["outputs"]["scans"]["batches"].as_u64().unwrap();
    assert!(
        sent > 5 && sent < 60,
        "the scans before the cut were replayed: {sent}"
    );
}

/// A 12-scan room recording in small uncompressed chunks with one byte of
/// chunk `nth` flipped (its CRC no longer matches), and that chunk's offset.
fn room_mcap_with_a_corrupt_chunk(nth: usize) -> (Vec<u8>, usize) {
    let mut raw = Raw::with(
        mcap::WriteOptions::new()
            .compression(None)
            .chunk_size(Some(4000)),
    );
    room_recording(&mut raw, 12, |_, _, _, _| {});
    let mut bytes = raw.finish();
    let at = find_nth_record(&bytes, OP_CHUNK, nth);
    bytes[at + 200] ^= 0x5a;
    (bytes, at)
}

#[test]
fn run_with_a_corrupt_chunk_completes_with_data_loss() {
    common::require_service_binaries();
    // The second chunk: the scan reader replays the scans before it.
    let (bytes, at) = room_mcap_with_a_corrupt_chunk(1);
    let d = Dir::new();
    let f = d.file("crc.mcap", &bytes);
    let o = lintel(&[
        "run",
        "-q",
        "--recording",
        s(&f),
        "--out",
        s(&d.path("runs")),
    ]);
    assert_fails(&o, 3, &["crc.mcap", &format!("byte offset {at}"), "CRC"]);
}

#[test]
fn run_with_a_corrupt_first_chunk_replays_the_later_ones() {
    common::require_service_binaries();
    // The first chunk (with the channel records): the scan reader reads on.
    let (bytes, at) = room_mcap_with_a_corrupt_chunk(0);
    let d = Dir::new();
    let f = d.file("first.mcap", &bytes);
    let runs = d.path("runs");
    let o = lintel(&["run", "-q", "--recording", s(&f), "--out", s(&runs)]);
    assert_fails(&o, 3, &["first.mcap", &format!("byte offset {at}"), "CRC"]);
    let stats: serde_json::Value =
        serde_json::from_slice(&std::fs::read(runs.join("latest/scan-reader.stats.json")).unwrap())
            .unwrap();
    let sent = stats["outputs"]["scans"]["batches"].as_u64().unwrap();
    assert!(
        sent > 0 && sent < 12,
        "the scans of the later chunks were replayed: {sent}"
    );
}

// ---------------------------------------------------------------- CARMEN: lintel convert carmen

fn flaser(n: usize, ranges: &str, tail: &str) -> String {
    format!("FLASER {n} {ranges} {tail}\n")
}

const POSE_TAIL: &str = "1.0 2.0 0.5 1.0 2.0 0.5 1071078718.46 nohost 0.0";

fn three_beams(t: f64) -> String {
    flaser(
        3,
        "1.0 2.0 3.0",
        &format!("1.0 2.0 0.5 1.0 2.0 0.5 {t} nohost 0.0"),
    )
}

/// Converting `log` fails with `needles`, and leaves an existing output intact.
fn convert_fails(name: &str, log: &str, code: i32, needles: &[&str]) {
    let d = Dir::new();
    let input = d.file(name, log);
    let output = d.path("out.mcap");
    let before = good_room_mcap(2);
    std::fs::write(&output, &before).unwrap();
    let o = lintel(&["convert", "carmen", s(&input), s(&output)]);
    assert_fails(&o, code, needles);
    assert_eq!(
        std::fs::read(&output).unwrap(),
        before,
        "the existing output is intact"
    );
    let mut expected = vec![name.to_string(), "out.mcap".to_string()];
    expected.sort();
    assert_eq!(listing(d.0.path()), expected, "no partial file left");
}

#[test]
fn carmen_line_missing_its_timestamp() {
    let log = format!(
        "{}{}FLASER 3 1.0 2.0 3.0 1.0 2.0 0.5 1.0 2.0 0.5\n",
        three_beams(1.0),
        three_beams(2.0)
    );
    convert_fails(
        "short.log",
        &log,
        1,
        &[
            "short.log:3",
            "field `timestamp`",
            "9 fields follow n, expected 10 or 12",
        ],
    );
}

#[test]
fn carmen_line_missing_ranges() {
    convert_fails(
        "ranges.log",
        &format!("{}FLASER 181 1.0 2.0\n", three_beams(1.0)),
        1,
        &["ranges.log:2", "field `range[2]`", "n = 181"],
    );
}

#[test]
fn carmen_line_missing_the_beam_count() {
    convert_fails("n.log", "FLASER\n", 1, &["n.log:1", "field `n`", "missing"]);
    convert_fails(
        "n2.log",
        "FLASER abc 1 2\n",
        1,
        &["n2.log:1", "field `n`", "`abc` is not a beam count"],
    );
}

#[test]
fn carmen_beam_count_near_usize_max() {
    // n + 2 wraps around: the line must be refused, not sliced or allocated.
    convert_fails(
        "huge.log",
        "FLASER 18446744073709551615 1 2 3 4 5 6\n",
        1,
        &["huge.log:1", "field `n`"],
    );
    convert_fails(
        "huge2.log",
        "FLASER 18446744073709551614 1 2 3 4 5 6 7\n",
        1,
        &["huge2.log:1", "field `n`"],
    );
}

#[test]
fn carmen_range_that_is_not_a_number() {
    convert_fails(
        "nan.log",
        &flaser(3, "1.0 x2 3.0", POSE_TAIL),
        1,
        &["nan.log:1", "field `range[1]`", "`x2` is not a number"],
    );
}

#[test]
fn carmen_pose_with_nan() {
    convert_fails(
        "pose.log",
        &flaser(
            3,
            "1.0 2.0 3.0",
            "nan 2.0 0.5 1.0 2.0 0.5 1071078718.46 nohost 0.0",
        ),
        1,
        &["pose.log:1", "field `x y theta`", "pose is not finite"],
    );
}

/// Issue 22: a real Radish log (MIT's Infinite Corridor) has negative stamps
/// and a wrapped 32-bit counter; it could not be converted ("-0.445999 is not
/// a time in seconds"). Broken stamps now come from the line order, counted.
#[test]
fn carmen_negative_and_wrapped_timestamps_convert_with_a_note() {
    let log = [
        flaser(
            3,
            "1.0 2.0 3.0",
            "1.0 2.0 0.5 1.0 2.0 0.5 -0.445999 nohost 0.0",
        ),
        flaser(3, "1.0 2.0 3.0", "1.0 2.0 0.5 1.0 2.0 0.5 12.5 nohost 0.0"),
        flaser(
            3,
            "1.0 2.0 3.0",
            "1.0 2.0 0.5 1.0 2.0 0.5 4.29497e+09 nohost 0.0",
        ),
        flaser(3, "1.0 2.0 3.0", "1.0 2.0 0.5 1.0 2.0 0.5 12.7 nohost 0.0"),
    ]
    .concat();
    let d = Dir::new();
    let input = d.file("mit.log", log);
    let out = d.path("o.mcap");
    let o = lintel(&["convert", "carmen", s(&input), s(&out)]);
    no_panic(&o);
    assert_eq!(o.code, Some(0), "{}", o.all());
    assert!(
        o.stderr.contains("2 scan(s) had no usable time stamp"),
        "{}",
        o.all()
    );
    assert!(o.stdout.contains("4 scans written"), "{}", o.all());
    let info = lintel(&["info", s(&out)]);
    assert!(
        info.stdout.contains("duration:  12.700 s"),
        "{}",
        info.all()
    );
    // A number that is no number is still an error naming the field.
    convert_fails(
        "time.log",
        &flaser(3, "1.0 2.0 3.0", "1.0 2.0 0.5 1.0 2.0 0.5 soon nohost 0.0"),
        1,
        &["time.log:1", "field `timestamp`", "`soon` is not a number"],
    );
}

#[test]
fn carmen_not_utf8() {
    let mut log = three_beams(1.0).into_bytes();
    log.extend_from_slice(b"FLASER 3 1.0 \xff\xfe 3.0\n");
    let d = Dir::new();
    let input = d.file("bin.log", &log);
    let o = lintel(&["convert", "carmen", s(&input), s(&d.path("o.mcap"))]);
    assert_fails(&o, 1, &["bin.log", "line 2", "UTF-8"]);
    assert!(!d.path("o.mcap").exists() && !d.path("o.mcap.partial").exists());
}

#[test]
fn carmen_truncated_gzip() {
    let mut log = String::new();
    for i in 0..200 {
        log.push_str(&three_beams(i as f64 + 1.0));
    }
    // A gzip member with one stored deflate block, cut halfway through it.
    let mut gz = vec![0x1f, 0x8b, 8, 0, 0, 0, 0, 0, 0, 0xff, 0x01];
    let n = log.len() as u16;
    gz.extend_from_slice(&n.to_le_bytes());
    gz.extend_from_slice(&(!n).to_le_bytes());
    gz.extend_from_slice(&log.as_bytes()[..log.len() / 2]);
    let d = Dir::new();
    let input = d.file("cut.log.gz", &gz);
    let o = lintel(&["convert", "carmen", s(&input), s(&d.path("o.mcap"))]);
    assert_fails(&o, 1, &["cut.log.gz"]);
    assert!(!d.path("o.mcap").exists() && !d.path("o.mcap.partial").exists());
}

#[test]
fn carmen_timestamps_going_backwards_are_restamped() {
    // Documented: stamps that do not increase are moved 100 ms after the
    // previous scan, and the conversion says how many.
    let log = format!(
        "{}{}{}",
        three_beams(5.0),
        three_beams(3.0),
        three_beams(3.0)
    );
    let d = Dir::new();
    let input = d.file("back.log", log);
    let out = d.path("o.mcap");
    let o = lintel(&["convert", "carmen", s(&input), s(&out)]);
    no_panic(&o);
    assert_eq!(o.code, Some(0), "{}", o.all());
    assert!(
        o.stderr
            .contains("2 scan(s) had a time stamp that did not increase"),
        "{}",
        o.all()
    );
    let info = lintel(&["info", s(&out)]);
    assert!(info.stdout.contains("duration:  0.200 s"), "{}", info.all());
}

#[test]
fn carmen_log_without_any_scan() {
    let d = Dir::new();
    let input = d.file(
        "empty.log",
        "# nothing here\nODOM 1 2 3 0 0 0 1.0 host 1.0\n",
    );
    let out = d.path("o.mcap");
    let o = lintel(&["convert", "carmen", s(&input), s(&out)]);
    assert_fails(&o, 1, &["empty.log", "no FLASER"]);
    assert!(!out.exists());
}

/// Issue 20, defect 7: a 4.7 MB `.gz` holding one 1 GiB line took `convert`
/// to 1.03 GiB and, under a 768 MiB limit, aborted (rc 134) leaving
/// `bomb.mcap.partial`. Lines are now read with a bound (1 MiB).
#[test]
fn carmen_gzip_bomb_of_one_long_line() {
    use std::io::Write;
    let d = Dir::new();
    let bomb = d.path("bomb.log.gz");
    {
        let f = std::fs::File::create(&bomb).unwrap();
        let mut gz = flate2::write::GzEncoder::new(f, flate2::Compression::fast());
        gz.write_all(three_beams(1.0).as_bytes()).unwrap();
        gz.write_all(b"FLASER 3 ").unwrap();
        let chunk = vec![b'9'; 1 << 20];
        for _ in 0..1024 {
            gz.write_all(&chunk).unwrap();
        }
        gz.write_all(b"\n").unwrap();
        gz.finish().unwrap();
    }
    let out = d.path("bomb.mcap");
    let o = lintel_with(
        &["convert", "carmen", s(&bomb), s(&out)],
        Some(SMALL_MEMORY),
    );
    assert_fails(&o, 1, &["bomb.log.gz:2:", "longer than 1048576 bytes"]);
    let left: Vec<_> = std::fs::read_dir(d.path("."))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter(|n| n.contains("mcap"))
        .collect();
    assert!(left.is_empty(), "nothing of the output is left: {left:?}");
    let o = lintel_with(
        &["segment", s(&bomb), "--out", s(&d.path("seg"))],
        Some(SMALL_MEMORY),
    );
    assert_fails(&o, 1, &["bomb.log.gz:2:", "longer than"]);
    // The graph's scan reader reads it the same way, before sending anything.
    let o = lintel_with(
        &[
            "run",
            "-q",
            "--recording",
            s(&bomb),
            "--out",
            s(&d.path("runs")),
        ],
        Some(SMALL_MEMORY),
    );
    no_panic(&o);
    assert_ne!(o.code, Some(0), "{}", o.all());
    assert!(
        o.stderr.contains("bomb.log.gz:2:") && o.stderr.contains("longer than"),
        "{}",
        o.all()
    );
}

#[test]
fn carmen_segment_names_the_line() {
    let d = Dir::new();
    let input = d.file("bad.log", format!("{}FLASER 3 1 2\n", three_beams(1.0)));
    let o = lintel(&["segment", s(&input), "--out", s(&d.path("out"))]);
    assert_fails(&o, 1, &["bad.log:2", "field `range[2]`"]);
}

// ---------------------------------------------------------------- segment maps

const MODEL: &str = "launch/models/hand-set.cralc";

const GOOD_MAP: &str = "\
L1_1:  (0.0,0.0) -- (0.5,0.0) W
L1_2:  (0.5,0.0) -- (0.6,0.0) D
L1_3:  (0.6,0.0) -- (1.2,0.0) W
L2_1:  (0.0,0.2) -- (1.2,0.2) W
";

/// Issue 21: `labels.csv` wrote ids unescaped, and CSV maps were split on
/// every comma. Ids with commas, quotes and spaces go through a run and
/// come back whole from both outputs.
#[test]
fn segment_map_ids_with_commas_and_quotes_survive_a_run() {
    let d = Dir::new();
    let map = d.file(
        "quoted.csv",
        "id,x1,y1,x2,y2,label\n\"wall, north\",0,0,2,0,wall\n\"the \"\"door\"\"\",2,0,2.9,0,door\nplain,2.9,0,5,0,wall\n",
    );
    let o = lintel(&[
        "run",
        "-q",
        "--segments",
        s(&map),
        "--out",
        s(&d.path("runs")),
    ]);
    no_panic(&o);
    assert_eq!(o.code, Some(0), "{}", o.all());
    let run = d.path("runs/latest");
    let mut rows = csv::Reader::from_path(run.join("labels.csv")).unwrap();
    let mut ids: Vec<String> = rows
        .records()
        .map(|r| {
            let r = r.unwrap();
            assert_eq!(r.len(), 9, "{r:?}");
            r[0].to_string()
        })
        .collect();
    ids.sort();
    assert_eq!(ids, ["plain", "the \"door\"", "wall, north"]);
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("labels.json")).unwrap()).unwrap();
    let mut json_ids: Vec<String> = json["segments"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["id"].as_str().unwrap().to_string())
        .collect();
    json_ids.sort();
    assert_eq!(json_ids, ids);
}

/// `lintel model ground` over `map` fails with `needles`; an existing
/// output network is left as it was.
fn ground_fails(name: &str, map: &str, needles: &[&str]) {
    let d = Dir::new();
    let m = d.file(name, map);
    let uai = d.file("net.uai", b"MARKOV\n0\n0\n");
    let o = lintel(&[
        "model",
        "ground",
        "--model",
        MODEL,
        "--segments",
        s(&m),
        "--scale",
        "10",
        "--uai",
        s(&uai),
    ]);
    assert_fails(&o, 1, needles);
    assert_eq!(std::fs::read(&uai).unwrap(), b"MARKOV\n0\n0\n");
    let mut expected = vec![name.to_string(), "net.uai".to_string()];
    expected.sort();
    assert_eq!(listing(d.0.path()), expected, "no other file written");
}

#[test]
fn segment_map_good_one_grounds() {
    // The control for the cases below: the same command on a good map works.
    let d = Dir::new();
    let m = d.file("good.map", GOOD_MAP);
    let uai = d.path("net.uai");
    let o = lintel(&[
        "model",
        "ground",
        "--model",
        MODEL,
        "--segments",
        s(&m),
        "--scale",
        "10",
        "--uai",
        s(&uai),
    ]);
    assert_eq!(o.code, Some(0), "{}", o.all());
    assert!(std::fs::read_to_string(&uai).unwrap().starts_with("BAYES"));
}

#[test]
fn segment_map_line_without_the_dash() {
    ground_fails(
        "dash.map",
        &GOOD_MAP.replace("L1_2:  (0.5,0.0) -- ", "L1_2:  (0.5,0.0) "),
        &["dash.map: line 2, column 18", "expected '--'"],
    );
}

#[test]
fn segment_map_line_without_a_colon() {
    ground_fails(
        "colon.map",
        &format!("{GOOD_MAP}L3_1 (0,0) -- (1,1) W\n"),
        &["colon.map: line 5", "malformed"],
    );
}

#[test]
fn segment_map_coordinate_not_a_number() {
    ground_fails(
        "nan.map",
        &GOOD_MAP.replace("(1.2,0.2)", "(1.2,zz)"),
        &["nan.map: line 4, column 26", "y2 'zz' is not a number"],
    );
}

#[test]
fn segment_map_nan_and_inf_coordinates() {
    ground_fails(
        "inf.map",
        &GOOD_MAP.replace("(0.6,0.0) -- (1.2,0.0)", "(0.6,0.0) -- (inf,0.0)"),
        &["inf.map: line 3", "x2 is not finite"],
    );
    ground_fails(
        "nan2.csv",
        "id,x1,y1,x2,y2,label\na,0,0,1,0,wall\nb,NaN,0,1,1,door\n",
        &["nan2.csv: line 3, column 3", "x1 is not finite"],
    );
}

#[test]
fn segment_map_zero_length_segment() {
    ground_fails(
        "zero.map",
        &format!("{GOOD_MAP}L3_1:  (0.3,0.4) -- (0.3,0.4) O\n"),
        &["zero.map: line 5, column 1", "zero-length segment"],
    );
    ground_fails(
        "zero.json",
        r#"{"segments": [{"id": "a", "x1": 0, "y1": 0, "x2": 1, "y2": 0},
                        {"id": "b", "x1": 2, "y1": 2, "x2": 2, "y2": 2}]}"#,
        &["zero.json: record 1", "zero-length segment"],
    );
}

#[test]
fn segment_map_duplicate_id() {
    ground_fails(
        "dup.map",
        &format!("{GOOD_MAP}L1_2:  (3,3) -- (4,4) W\n"),
        &["dup.map: line 5", "duplicate id 'L1_2'", "first at line 2"],
    );
}

#[test]
fn segment_map_unknown_label() {
    ground_fails(
        "label.map",
        &GOOD_MAP.replace(") D", ") Window"),
        &["label.map: line 2", "unknown label 'Window'"],
    );
}

#[test]
fn segment_map_csv_with_a_missing_field() {
    ground_fails(
        "short.csv",
        "id,x1,y1,x2,y2,label\na,0,0,1,0,wall\nb,0,0,1\n",
        &["short.csv: line 3, column 1", "4 fields, the header has 6"],
    );
    ground_fails(
        "header.csv",
        "id,x1,y1,x2,label\na,0,0,1,wall\n",
        &["header.csv: line 1", "missing field 'y2"],
    );
}

#[test]
fn segment_map_json_syntax_error() {
    ground_fails(
        "broken.json",
        "{\"segments\": [\n  {\"id\": \"a\", \"x1\": 0, \"y1\": 0, \"x2\": 1, \"y2\": 0},\n  {\"id\": \"b\", \"x1\": 0,,\n]}\n",
        &["broken.json: line 3, column", "JSON"],
    );
    ground_fails(
        "field.json",
        "[{\"id\": \"a\", \"x1\": 0, \"y1\": \"zero\", \"x2\": 1, \"y2\": 0}]",
        &["field.json: record 0, field 'y1'"],
    );
}

#[test]
fn segment_map_unknown_extension() {
    ground_fails(
        "map.txt",
        GOOD_MAP,
        &["map.txt", "unsupported segment map format"],
    );
}

#[test]
fn eval_recordings_names_the_missing_and_the_unsimulated_recording() {
    let d = Dir::new();
    let report = d.path("report.json");
    let missing = d.path("missing.mcap");
    let o = lintel(&[
        "eval",
        "--recordings",
        s(&missing),
        "--fixed",
        "--model",
        "launch/models/hand-set.cralc",
        "--report",
        s(&report),
    ]);
    assert_fails(&o, 1, &["missing.mcap", "does not exist"]);
    // A recording without ground truth: nothing to score against.
    let plain = d.file("room.mcap", good_room_mcap(30));
    let o = lintel(&[
        "eval",
        "--recordings",
        s(&plain),
        "--fixed",
        "--model",
        "launch/models/hand-set.cralc",
        "--report",
        s(&report),
    ]);
    assert_fails(&o, 1, &["room.mcap", "ground truth"]);
    assert!(!report.exists(), "no report of a failed evaluation");
}

#[test]
fn eval_names_the_malformed_map() {
    let d = Dir::new();
    let good = d.file("good.map", GOOD_MAP);
    let bad = d.file("bad.map", GOOD_MAP.replace("(0.0,0.2)", "(0.0;0.2)"));
    let report = d.path("report.json");
    let o = lintel(&[
        "eval",
        "--maps",
        s(&good),
        s(&bad),
        "--model",
        "launch/models/full-template.cralc",
        "--scale",
        "10",
        "--report",
        s(&report),
    ]);
    assert_fails(
        &o,
        1,
        &["bad.map: line 4, column 9", "x1 '0.0;0.2' is not a number"],
    );
    assert!(!report.exists(), "no report of a failed evaluation");
}

#[test]
fn run_with_a_malformed_segment_map() {
    common::require_service_binaries();
    let d = Dir::new();
    let m = d.file(
        "bad.map",
        GOOD_MAP.replace("(0.5,0.0) -- (0.6,0.0)", "(0.5,0.0) -- (0.5,0.0)"),
    );
    let o = lintel(&[
        "run",
        "-q",
        "--segments",
        s(&m),
        "--scale",
        "10",
        "--out",
        s(&d.path("runs")),
    ]);
    assert_fails(&o, 1, &["bad.map: line 2", "zero-length segment"]);
}

// ---------------------------------------------------------------- manifests

const GOOD_MANIFEST: &str = r#"[graph]
name = "t"

[[node]]
id = "scan-reader"
service = "scan-reader"
outputs = { scans = "scans" }

[[node]]
id = "segmenter"
service = "segmenter"
inputs = { scans = "scan-reader/scans" }
outputs = { segments = "segments" }
"#;

#[test]
fn manifest_good_one_validates() {
    let d = Dir::new();
    let m = d.file("good.toml", GOOD_MANIFEST);
    let o = lintel(&["validate", s(&m)]);
    assert_eq!(o.code, Some(0), "{}", o.all());
}

#[test]
fn manifest_unknown_fields() {
    let d = Dir::new();
    let m = d.file(
        "unknown.toml",
        GOOD_MANIFEST
            .replace("name = \"t\"", "name = \"t\"\ncolour = \"red\"")
            .replace(
                "service = \"segmenter\"",
                "service = \"segmenter\"\nreplica = 2",
            ),
    );
    let o = lintel(&["validate", s(&m)]);
    assert_fails(
        &o,
        1,
        &[
            "unknown.toml:3",
            "colour",
            "unknown.toml:13",
            "replica",
            "2 problems",
        ],
    );
}

#[test]
fn manifest_cycle() {
    let d = Dir::new();
    let m = d.file(
        "cycle.toml",
        r#"[graph]
name = "loop"

[[node]]
id = "features"
service = "feature-builder"
inputs = { segments = "seg/segments" }
outputs = { features = "features" }

[[node]]
id = "seg"
service = "segmenter"
inputs = { scans = "features/features" }
outputs = { segments = "segments" }
"#,
    );
    let o = lintel(&["validate", s(&m)]);
    assert_fails(&o, 1, &["cycle.toml:", "cycle"]);
    assert!(
        o.stderr.contains("features") && o.stderr.contains("seg"),
        "{}",
        o.all()
    );
}

#[test]
fn manifest_missing_binary() {
    let d = Dir::new();
    let m = d.file(
        "missing.toml",
        GOOD_MANIFEST
            .replace(
                "name = \"t\"",
                "name = \"t\"\nallow_external_binaries = true",
            )
            .replace(
                "service = \"segmenter\"",
                "path = \"bin/no-such-segmenter\"",
            ),
    );
    let o = lintel(&["validate", s(&m)]);
    assert_fails(
        &o,
        1,
        &[
            "missing.toml:12:8",
            "node 'segmenter', field 'path'",
            "bin/no-such-segmenter does not exist",
        ],
    );
    common::require_service_binaries();
    let runs = d.path("runs");
    let o = lintel(&["run", "-q", "--manifest", s(&m), "--out", s(&runs)]);
    assert_fails(&o, 1, &["no-such-segmenter"]);
}

#[test]
fn manifest_not_toml() {
    let d = Dir::new();
    let m = d.file("syntax.toml", "[graph\nname = \"x\"\n");
    let o = lintel(&["validate", s(&m)]);
    assert_fails(&o, 1, &["syntax.toml:1"]);
    let o = run_manifest(&d, &m);
    assert_fails(&o, 1, &["syntax.toml:1"]);
    assert!(
        !d.path("runs").exists(),
        "no run directory for a manifest that does not load"
    );
}

/// Issue 20, defect 2: a loader variable in a node's `env` would run any
/// library in a workspace service; it needs `allow_external_binaries`.
#[test]
fn manifest_env_with_a_loader_variable() {
    let d = Dir::new();
    let m = d.file(
        "preload.toml",
        GOOD_MANIFEST.replace(
            "service = \"scan-reader\"\n",
            "service = \"scan-reader\"\nenv = { RUST_LOG = \"info\", LD_PRELOAD = \"/tmp/evil.so\" }\n",
        ),
    );
    let o = lintel(&["validate", s(&m)]);
    assert_fails(
        &o,
        1,
        &[
            "preload.toml:7:41",
            "node 'scan-reader', field 'env.LD_PRELOAD'",
            "makes the process load code",
            "allow_external_binaries = true",
        ],
    );
    let o = run_manifest(&d, &m);
    assert_fails(&o, 1, &["preload.toml:7:41", "env.LD_PRELOAD"]);
    assert!(
        !d.path("runs").exists(),
        "nothing runs for a manifest that does not load"
    );
    // A key holding '=' would reach the process as another variable.
    let m = d.file(
        "equals.toml",
        GOOD_MANIFEST
            .replace(
                "name = \"t\"",
                "name = \"t\"\nallow_external_binaries = true",
            )
            .replace(
                "service = \"scan-reader\"\n",
                "service = \"scan-reader\"\nenv = { \"LD_PRELOAD=/tmp/evil.so\" = \"\" }\n",
            ),
    );
    let o = lintel(&["validate", s(&m)]);
    assert_fails(
        &o,
        1,
        &["equals.toml:8:", "is not an environment variable name"],
    );
}

/// Issue 20, defect 8: more replicas than the bus sets each edge up for
/// failed at run time (`ExceedsMaxSupportedPublishers`, restarts, exit 0).
#[test]
fn manifest_with_more_replicas_than_the_bus_allows() {
    let d = Dir::new();
    let text = std::fs::read_to_string(root().join("launch/default.toml")).unwrap();
    let line = text
        .lines()
        .position(|l| l.starts_with("replicas = \"auto\""))
        .unwrap()
        + 1;
    let m = d.file(
        "many.toml",
        text.replacen("replicas = \"auto\"", "replicas = 10000", 1),
    );
    let o = lintel(&["validate", s(&m)]);
    assert_fails(
        &o,
        1,
        &[
            &format!("many.toml:{line}:12"),
            "field 'replicas'",
            "replicas = 10000 is more than the bus allows: at most 64",
        ],
    );
    let o = run_manifest(&d, &m);
    assert_fails(&o, 1, &[&format!("many.toml:{line}:12"), "at most 64"]);
    // `--workers` is the same count.
    let o = lintel(&["run", "--workers", "100", "--out", s(&d.path("runs"))]);
    assert_fails(
        &o,
        2,
        &[
            "--workers",
            "100 workers is more than the bus allows: at most 64",
        ],
    );
    assert!(!d.path("runs").exists(), "nothing runs");
}

#[test]
fn manifest_that_does_not_exist() {
    let o = lintel(&["validate", "no/such/manifest.toml"]);
    assert_fails(&o, 1, &["no/such/manifest.toml", "cannot read"]);
}

// ---------------------------------------------------------------- ontologies

fn model_check_fails(name: &str, text: &str, needles: &[&str]) {
    let d = Dir::new();
    let f = d.file(name, text);
    let o = lintel(&["model", "check", s(&f)]);
    assert_fails(&o, 1, needles);
}

#[test]
fn ontology_cycle() {
    model_check_fails(
        "cycle.cralc",
        "sort S\nconcept A, B : S\nrole r : S -> S\nP(r) = 0.5\nP(A | B) = 0.3\nB == some r.A\n",
        &["cycle.cralc:", "cyclic", "A → B"],
    );
}

/// Issue 20, defect 10: `include "/dev/zero"` read 2 GB; a device, a FIFO
/// or a directory is refused, and a file's size is bounded.
#[test]
fn ontology_include_of_a_device_a_directory_or_a_huge_file() {
    let d = Dir::new();
    let f = d.file("zero.cralc", "sort S\ninclude \"/dev/zero\"\n");
    let o = lintel_with(&["model", "check", s(&f)], Some(SMALL_MEMORY));
    assert_fails(
        &o,
        1,
        &[
            "zero.cralc:2:",
            "/dev/zero",
            "it is a device, not a regular file",
        ],
    );
    let f = d.file("dir.cralc", "sort S\ninclude \".\"\n");
    let o = lintel(&["model", "check", s(&f)]);
    assert_fails(
        &o,
        1,
        &["dir.cralc:2:", "it is a directory, not a regular file"],
    );
    // A sparse file of 17 MiB (the limit is 16 MiB).
    let big = std::fs::File::create(d.path("big.cralc")).unwrap();
    big.set_len(17 << 20).unwrap();
    let f = d.file("includes-big.cralc", "include \"big.cralc\"\n");
    let o = lintel_with(&["model", "check", s(&f)], Some(SMALL_MEMORY));
    assert_fails(&o, 1, &["includes-big.cralc:1:", "larger than 16 MiB"]);
    // The top-level file too.
    let o = lintel(&["model", "check", "/dev/zero"]);
    assert_fails(&o, 1, &["/dev/zero", "not a regular file"]);
}

/// Issue 20, defect 10: an include chain of 10,000 files overflowed the
/// stack (SIGSEGV); includes are now followed on an explicit stack.
#[test]
fn ontology_include_chain_of_ten_thousand_files() {
    let d = Dir::new();
    let n = 10_000;
    for i in 0..n {
        let next = if i + 1 < n {
            format!("include \"c{}.cralc\"\n", i + 1)
        } else {
            "sort S\n".to_string()
        };
        d.file(
            &format!("c{i}.cralc"),
            format!("{next}concept A{i} : S\nP(A{i}) = 0.5\n"),
        );
    }
    let o = lintel(&["model", "check", s(&d.path("c0.cralc"))]);
    no_panic(&o);
    assert_eq!(o.code, Some(0), "{}", o.all());
}

#[test]
fn ontology_include_cycle() {
    let d = Dir::new();
    d.file("a.cralc", "include \"b.cralc\"\nsort S\n");
    let b = d.file("b.cralc", "include \"a.cralc\"\nconcept A : S\n");
    let o = lintel(&["model", "check", s(&b)]);
    assert_fails(&o, 1, &["a.cralc:1", "include cycle"]);
}

#[test]
fn ontology_bad_intervals() {
    model_check_fails(
        "interval.cralc",
        "sort S\nconcept A, B : S\nP(A) in [0.6, 0.2]\nP(B) = 1.5\n",
        &[
            "interval.cralc:3:",
            "[0.6, 0.2] is not a probability interval",
            "interval.cralc:4:",
            "[1.5, 1.5]",
            "error(s)",
        ],
    );
}

#[test]
fn ontology_undeclared_names() {
    model_check_fails(
        "names.cralc",
        "sort S\nconcept A : S\nP(A | Bogus) = 0.3\nA <= some nope.A\n",
        &[
            "names.cralc:3:",
            "'Bogus' is not declared",
            "names.cralc:4:",
            "'nope' is not declared",
        ],
    );
}

#[test]
fn ontology_syntax_error() {
    model_check_fails(
        "syntax.cralc",
        "sort S\nconcept A : S\nP(A) = = 0.3\n",
        &["syntax.cralc:3:", "syntax error"],
    );
}

#[test]
fn ontology_bad_model_in_ground() {
    let d = Dir::new();
    let model = d.file(
        "bad.cralc",
        "sort Segment\npartition SegType : Segment = {Door, Wall}\nP(SegType) = (0.7, 0.7)\n",
    );
    let map = d.file("good.map", GOOD_MAP);
    let uai = d.path("net.uai");
    let o = lintel(&[
        "model",
        "ground",
        "--model",
        s(&model),
        "--segments",
        s(&map),
        "--scale",
        "10",
        "--uai",
        s(&uai),
    ]);
    assert_fails(&o, 1, &["bad.cralc:3:"]);
    assert!(!uai.exists());
}

// ---------------------------------------------------------------- UAI networks

fn solve_fails(name: &str, text: &str, needles: &[&str]) {
    let d = Dir::new();
    let f = d.file(name, text);
    let o = lintel(&["solve", s(&f)]);
    assert_fails(&o, 1, needles);
    assert!(o.stdout.is_empty(), "no solution printed: {}", o.stdout);
}

#[test]
fn uai_wrong_table_size() {
    solve_fails(
        "size.uai",
        "BAYES\n2\n2 3\n2\n1 0\n2 0 1\n2\n0.4 0.6\n5\n0.1 0.2 0.7 0.3 0.3\n",
        &[
            "size.uai:9",
            "factor 1: table has 5 entries, its scope needs 6",
        ],
    );
}

#[test]
fn uai_table_with_too_few_entries() {
    solve_fails(
        "few.uai",
        "MARKOV\n2\n2 2\n1\n2 0 1\n4\n1.0 2.0 3.0\n",
        &["few.uai:", "ends early", "entry 3 of the table of factor 0"],
    );
}

#[test]
fn uai_bad_scope_and_values() {
    solve_fails(
        "scope.uai",
        "BAYES\n2\n2 2\n1\n2 0 7\n4\n0.5 0.5 0.5 0.5\n",
        &[
            "scope.uai:5",
            "factor 0: scope names variable 7, but the network has 2 variables",
        ],
    );
    solve_fails(
        "value.uai",
        "BAYES\n1\n2\n1\n1 0\n2\n0.5 -0.5\n",
        &["value.uai:7", "factor 0: entry 1 is -0.5"],
    );
    solve_fails(
        "pre.uai",
        "BAYESIAN\n1\n2\n",
        &["pre.uai:1", "unknown preamble `BAYESIAN`"],
    );
}

#[test]
fn uai_evidence_out_of_range() {
    let d = Dir::new();
    let net = d.file("net.uai", "BAYES\n1\n2\n1\n1 0\n2\n0.4 0.6\n");
    let ev = d.file("net.uai.evid", "1 0 5\n");
    let o = lintel(&["solve", s(&net), "--evid", s(&ev)]);
    assert_fails(&o, 1, &["net.uai.evid:1", "value 5, its cardinality is 2"]);
}

#[test]
fn uai_table_size_overflowing_usize() {
    // 64 binary variables in one scope: 2^64 entries. The reader must refuse
    // the factor, not accept an empty table because the product wrapped.
    let mut text = String::from("MARKOV\n64\n");
    text.push_str(&vec!["2"; 64].join(" "));
    text.push_str("\n1\n64 ");
    text.push_str(&(0..64).map(|v| v.to_string()).collect::<Vec<_>>().join(" "));
    text.push_str("\n0\n");
    solve_fails("overflow.uai", &text, &["overflow.uai", "factor 0"]);
}

#[test]
fn uai_huge_table_size_is_not_allocated() {
    // Three variables of cardinality 2^16 and a factor over them that claims
    // all its 2^48 entries, with one present: an error, not a 2 PiB
    // allocation. (A cardinality of 2^37 is now refused on its own: see
    // `uai_huge_cardinality_is_refused`.)
    let text = "MARKOV\n3\n65536 65536 65536\n1\n3 0 1 2\n281474976710656\n1.0\n";
    let d = Dir::new();
    let f = d.file("huge.uai", text);
    let o = lintel_with(&["solve", s(&f)], Some(SMALL_MEMORY));
    assert_fails(&o, 1, &["huge.uai", "factor 0", "more than"]);
}

/// Issue 20, defect 10: `MARKOV 1 4294967296 0` (22 bytes) aborted with a
/// 34 GB allocation; 2^20 took three minutes to solve.
#[test]
fn uai_huge_cardinality_is_refused() {
    let d = Dir::new();
    let f = d.file("card.uai", "MARKOV 1 4294967296 0");
    let o = lintel_with(&["solve", s(&f)], Some(SMALL_MEMORY));
    assert_fails(
        &o,
        1,
        &[
            "card.uai:1: token 3",
            "variable 0 has cardinality 4294967296, more than 65536",
        ],
    );
    // Many variables, each allowed: their sum is bounded.
    let f = d.file(
        "many.uai",
        format!("MARKOV\n2000\n{}\n0\n", "65536 ".repeat(2000)),
    );
    let o = lintel_with(&["solve", s(&f)], Some(SMALL_MEMORY));
    assert_fails(
        &o,
        1,
        &[
            "many.uai:3:",
            "add up to more than 67108864 values (at variable 1024)",
        ],
    );
    // At the bound it solves.
    let f = d.file("ok.uai", "MARKOV 1 65536 0");
    let o = lintel_with(&["solve", s(&f)], Some(SMALL_MEMORY));
    assert_eq!(o.code, Some(0), "{}", o.all());
}

// ---------------------------------------------------------------- usage

#[test]
fn usage_errors_exit_2() {
    let o = lintel(&["info"]);
    assert_fails(&o, 2, &["FILE"]);
    let o = lintel(&["convert", "carmen", "only-one-arg.log"]);
    assert_fails(&o, 2, &["OUTPUT"]);
    let o = lintel(&["solve", "x.uai", "--method", "magic"]);
    assert_fails(&o, 2, &["magic"]);
}

#[test]
fn carmen_timestamp_beyond_a_ros2_time() {
    // CARMEN times are seconds as f64; an MCAP holds int32 seconds. (As
    // the first stamp: after others, a jump of decades is a broken stamp,
    // replaced from the line order.)
    convert_fails(
        "late.log",
        &flaser(
            3,
            "1.0 2.0 3.0",
            "1.0 2.0 0.5 1.0 2.0 0.5 3000000000 nohost 0.0",
        ),
        1,
        &["late.log:1", "field `timestamp`", "after 2038"],
    );
}

#[test]
fn model_ground_over_an_existing_network_replaces_it_whole() {
    let d = Dir::new();
    let m = d.file("good.map", GOOD_MAP);
    let uai = d.file("net.uai", b"MARKOV\n0\n0\n");
    let o = lintel(&[
        "model",
        "ground",
        "--model",
        MODEL,
        "--segments",
        s(&m),
        "--scale",
        "10",
        "--uai",
        s(&uai),
    ]);
    assert_eq!(o.code, Some(0), "{}", o.all());
    let text = std::fs::read_to_string(&uai).unwrap();
    assert!(text.starts_with("BAYES"), "{text}");
    let mut names = listing(d.0.path());
    names.sort();
    assert_eq!(
        names,
        vec!["good.map".to_string(), "net.uai".into()],
        "no temporary file left"
    );
    // What was written reads back as a network lintel can solve.
    let o = lintel(&["solve", s(&uai)]);
    assert_eq!(o.code, Some(0), "{}", o.all());
}

#[test]
fn train_names_the_bad_map_and_keeps_the_old_model() {
    let d = Dir::new();
    let good = d.file("good.map", GOOD_MAP);
    let bad = d.file("bad.map", format!("{GOOD_MAP}L9_1:  (1,1) -- (1,1) W\n"));
    let out = d.file("learned.cralc", "# the model of yesterday\n");
    let o = lintel(&[
        "train",
        "--maps",
        s(&good),
        s(&bad),
        "--model",
        "launch/models/full-template.cralc",
        "--scale",
        "10",
        "--out",
        s(&out),
    ]);
    assert_fails(&o, 1, &["bad.map: line 5, column 1", "zero-length segment"]);
    assert_eq!(
        std::fs::read_to_string(&out).unwrap(),
        "# the model of yesterday\n"
    );
}

#[test]
fn train_names_the_bad_template() {
    let d = Dir::new();
    let good = d.file("good.map", GOOD_MAP);
    let model = d.file(
        "template.cralc",
        "sort Segment\npartition SegType : Segment = {Door, Wall, Other}\nP(SegType) = (?, ?)\n",
    );
    let out = d.path("learned.cralc");
    let o = lintel(&[
        "train",
        "--maps",
        s(&good),
        "--model",
        s(&model),
        "--out",
        s(&out),
    ]);
    assert_fails(&o, 1, &["template.cralc:3:"]);
    assert!(!out.exists());
}

#[test]
fn features_of_a_bad_map_and_a_bad_scale() {
    let d = Dir::new();
    let bad = d.file("bad.csv", "id,x1,y1,x2,y2\na,0,0,1,0\na,1,1,2,2\n");
    let o = lintel(&["features", "--segments", s(&bad)]);
    assert_fails(
        &o,
        1,
        &["bad.csv: line 3", "duplicate id 'a'", "first at line 2"],
    );
    let good = d.file("good.map", GOOD_MAP);
    let o = lintel(&["features", "--segments", s(&good), "--scale", "nan"]);
    assert_fails(
        &o,
        1,
        &["good.map", "scale NaN must be finite and positive"],
    );
}

#[test]
fn run_with_a_malformed_carmen_log() {
    common::require_service_binaries();
    let d = Dir::new();
    let log = d.file(
        "bad.log",
        format!("{}{}FLASER 3 1.0 2.0\n", three_beams(1.0), three_beams(2.0)),
    );
    let o = lintel(&[
        "run",
        "-q",
        "--recording",
        s(&log),
        "--out",
        s(&d.path("runs")),
    ]);
    assert_fails(&o, 1, &["bad.log:3", "field `range[2]`"]);
}

#[test]
fn bench_ipc_pinned_to_a_cpu_that_does_not_exist() {
    let o = lintel(&["bench", "ipc", "--cpus", "0,4096", "--skip-replay"]);
    assert_fails(&o, 1, &["--cpus", "CPU 4096 does not exist"]);
}

#[test]
fn run_pinned_to_a_cpu_this_machine_lacks() {
    let d = Dir::new();
    let m = d.file(
        "pinned.toml",
        GOOD_MANIFEST.replace(
            "service = \"segmenter\"",
            "service = \"segmenter\"\ncpus = [1023]",
        ),
    );
    let o = run_manifest(&d, &m);
    assert_fails(
        &o,
        1,
        &[
            "pinned.toml:12:8",
            "node 'segmenter', field 'cpus'",
            "CPU 1023 is not available here",
        ],
    );
}

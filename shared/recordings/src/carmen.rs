//! Radish CARMEN text logs (plain or gzipped): `FLASER` lines become [`LaserScan`]s.
//!
//! Line format (old-style front laser):
//! `FLASER n r1 .. rn x y theta odom_x odom_y odom_theta timestamp [host logger_timestamp]`.
//! The corrected pose `x y theta` (of the laser) is the scan's pose; the raw
//! odometry `odom_x odom_y odom_theta` (of the robot) is kept aside
//! ([`CarmenReader::odometry`]), and every other message type (`ODOM`,
//! `NEFF`, `RLASER`, ...) is skipped.
//!
//! Beam geometry follows CARMEN's own reader (`carmen_laser_guess_*` in
//! `readlog.c`): a SICK LMS starts at -90°; 180/181 beams are 1° apart,
//! 360/361 beams 0.5° apart (the 180- and 360-beam variants drop the last
//! beam, they do not stretch over the full 180°). `PARAM
//! laser_front_laser_resolution` (degrees) and `laser_front_laser_fov`
//! (radians) override the guess when the log states them.
//!
//! Ranges of 80 m and more are the LMS's "no return" codes (81.83, 81.91 and
//! noise just above 80): `range_max` is 80 m so they are invalid readings.
//!
//! Time stamps: several logs carry no usable time (all zero, or printed with
//! `%g` so that every scan shares one value). Stamps are therefore made
//! strictly increasing: a scan whose time is not after the previous scan's is
//! stamped [`REPAIR_PERIOD_NS`] after it; [`CarmenReader::repaired_stamps`]
//! counts how many were moved.

use std::fs::File;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};

use geometry::Pose2;

use crate::error::RecordingError;
use crate::scan::{LaserScan, Recording};

/// Range of a SICK LMS (metres): readings at or above it mean "no return".
pub const CARMEN_RANGE_MAX: f32 = 80.0;
/// Readings below this (metres) are not returns either.
pub const CARMEN_RANGE_MIN: f32 = 0.01;
/// Spacing given to scans whose log time does not increase (a 10 Hz laser).
pub const REPAIR_PERIOD_NS: u64 = 100_000_000;
/// The longest line a log may have. A `FLASER` line of 1,081 beams is about
/// 10 KiB; a longer line is not a CARMEN message (a gzip bomb of one 1 GiB
/// line took the reader to 1 GiB of memory before this bound).
pub const MAX_LINE_BYTES: usize = 1 << 20;

/// A forward jump larger than this (a day) between two log times is a
/// broken stamp, not time passing: a wrapped 32-bit counter reads
/// 4.29497e+09 after stamps of a few thousand seconds.
pub const MAX_STAMP_JUMP_NS: u64 = 86_400 * 1_000_000_000;

/// Where a scan's time comes from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum CarmenTimestamps {
    /// The log's own stamps, where they are usable; a stamp that is
    /// negative, not finite, or a jump of more than a day after the last
    /// usable one is replaced by the previous scan's time plus
    /// [`REPAIR_PERIOD_NS`] (counted in [`CarmenReader::broken_stamps`]).
    #[default]
    Log,
    /// The line order alone: scan k at k × [`REPAIR_PERIOD_NS`].
    Index,
}

/// Laser geometry stated by `PARAM` lines of the log.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CarmenLaserParams {
    /// `laser_front_laser_fov`, radians.
    pub fov: Option<f64>,
    /// `laser_front_laser_resolution`, degrees.
    pub resolution_deg: Option<f64>,
    /// `robot_frontlaser_offset`: metres the laser sits ahead of the robot's
    /// centre.
    pub laser_offset: Option<f64>,
    /// `robot_frontlaser_side_offset`: metres to the robot's left.
    pub laser_side_offset: Option<f64>,
    /// `robot_frontlaser_angular_offset`: radians, counter-clockwise.
    pub laser_angular_offset: Option<f64>,
}

impl CarmenLaserParams {
    /// The laser's pose on the robot (base_link → laser): the stated
    /// offsets, each 0 when the log does not state it (or not finitely).
    pub fn laser_mount(&self) -> Pose2 {
        let or_zero = |v: Option<f64>| v.filter(|v| v.is_finite()).unwrap_or(0.0);
        Pose2::new(
            or_zero(self.laser_offset),
            or_zero(self.laser_side_offset),
            or_zero(self.laser_angular_offset),
        )
    }

    /// `(angle_min, angle_increment)` in radians for a scan of `n` beams.
    pub fn beam_geometry(&self, n: usize) -> (f32, f32) {
        use std::f64::consts::PI;
        let nominal_fov = match n {
            400 | 401 => 100f64.to_radians(),
            _ => PI,
        };
        // A field of view beyond a full turn is not a laser's (found by
        // fuzzing: `fov 1e308` made the beam geometry infinite); such a PARAM
        // is ignored like one that does not parse.
        let fov = self
            .fov
            .filter(|f| f.is_finite() && *f > 0.0 && *f <= 2.0 * PI)
            .unwrap_or(nominal_fov);
        let guessed_increment = match n {
            180 | 181 => PI / 180.0,
            360 | 361 => PI / 360.0,
            400 | 401 => PI / 720.0,
            _ if n > 1 => fov / (n - 1) as f64,
            _ => fov,
        };
        let increment = self
            .resolution_deg
            .map(f64::to_radians)
            // A resolution that does not fit the beams into the field of view
            // (plus one step of slack) is not about this laser.
            .filter(|r| {
                r.is_finite()
                    && *r > 0.0
                    && *r <= 2.0 * PI
                    && r * (n.max(1) - 1) as f64 <= fov + r * 1.01
            })
            .unwrap_or(guessed_increment);
        ((-fov / 2.0) as f32, increment as f32)
    }
}

/// Streaming reader of the `FLASER` scans of a CARMEN log.
pub struct CarmenReader {
    path: PathBuf,
    lines: Box<dyn BufRead + Send>,
    line_no: usize,
    buf: String,
    params: CarmenLaserParams,
    last_stamp_ns: Option<u64>,
    /// The last stamp taken from the log as it was (for the jump check).
    last_log_ns: Option<u64>,
    repaired_stamps: usize,
    broken_stamps: usize,
    scans: u64,
    timestamps: CarmenTimestamps,
    failed: bool,
    /// `odom_x odom_y odom_theta` of the last scan, when numbers.
    odometry: Option<Pose2>,
}

impl CarmenReader {
    /// Opens a plain or gzipped log (gzip is recognised by its magic bytes).
    pub fn open(path: &Path) -> Result<Self, RecordingError> {
        let file = File::open(path).map_err(|e| RecordingError::io(path, e))?;
        let mut file = BufReader::with_capacity(1 << 16, file);
        let magic = file.fill_buf().map_err(|e| RecordingError::io(path, e))?;
        let gzipped = magic.len() >= 2 && magic[0] == 0x1f && magic[1] == 0x8b;
        let lines: Box<dyn BufRead + Send> = if gzipped {
            Box::new(BufReader::with_capacity(
                1 << 16,
                flate2::read::MultiGzDecoder::new(file),
            ))
        } else {
            Box::new(file)
        };
        Ok(Self::from_reader(path, lines))
    }

    /// Reads a log from any reader; `path` is only used in error messages.
    pub fn from_reader(path: &Path, reader: impl Read + Send + 'static) -> Self {
        Self {
            path: path.to_path_buf(),
            lines: Box::new(BufReader::new(reader)),
            line_no: 0,
            buf: String::new(),
            params: CarmenLaserParams::default(),
            last_stamp_ns: None,
            last_log_ns: None,
            repaired_stamps: 0,
            broken_stamps: 0,
            scans: 0,
            timestamps: CarmenTimestamps::Log,
            failed: false,
            odometry: None,
        }
    }

    /// The robot's raw odometry pose (`odom_x odom_y odom_theta`) of the
    /// last scan read; `None` when those fields are not finite numbers.
    pub fn odometry(&self) -> Option<Pose2> {
        self.odometry
    }

    /// Chooses where scan times come from (the log's stamps by default).
    pub fn with_timestamps(mut self, timestamps: CarmenTimestamps) -> Self {
        self.timestamps = timestamps;
        self
    }

    /// How many scans so far had a log stamp that could not be used
    /// (negative, not finite, or a jump of more than a day) and were
    /// stamped [`REPAIR_PERIOD_NS`] after the previous scan.
    pub fn broken_stamps(&self) -> usize {
        self.broken_stamps
    }

    /// 1-based number of the line read last (of the last scan yielded).
    pub fn line(&self) -> usize {
        self.line_no
    }

    /// Laser parameters seen so far.
    pub fn params(&self) -> CarmenLaserParams {
        self.params
    }

    /// How many scans so far had a time stamp that did not increase and were
    /// re-stamped [`REPAIR_PERIOD_NS`] after the previous scan.
    pub fn repaired_stamps(&self) -> usize {
        self.repaired_stamps
    }

    fn line_error(&self, field: impl Into<String>, problem: impl Into<String>) -> RecordingError {
        RecordingError::CarmenLine {
            path: self.path.clone(),
            line: self.line_no,
            field: field.into(),
            problem: problem.into(),
        }
    }

    fn read_param(&mut self) {
        let mut words = self.buf.split_ascii_whitespace().skip(1);
        let (Some(name), Some(value)) = (words.next(), words.next()) else {
            return;
        };
        let value: Option<f64> = value.parse().ok();
        match name {
            "laser_front_laser_fov" => self.params.fov = value,
            // fhw spells it without the inner underscore.
            "laser_front_laser_resolution" | "laser_frontlaser_resolution" => {
                self.params.resolution_deg = value
            }
            "robot_frontlaser_offset" => self.params.laser_offset = value,
            "robot_frontlaser_side_offset" => self.params.laser_side_offset = value,
            "robot_frontlaser_angular_offset" => self.params.laser_angular_offset = value,
            _ => {}
        }
    }

    fn parse_flaser(&mut self) -> Result<LaserScan, RecordingError> {
        let words: Vec<&str> = self.buf.split_ascii_whitespace().collect();
        let n_word = words
            .get(1)
            .ok_or_else(|| self.line_error("n", "missing"))?;
        let n: usize = n_word
            .parse()
            .map_err(|_| self.line_error("n", format!("`{n_word}` is not a beam count")))?;
        if n == 0 {
            // A scan without beams is no scan (the MCAP reader refuses one too).
            return Err(self.line_error("n", "a scan needs at least one beam, n is 0"));
        }
        // `2 + n` must not wrap (a wrapped sum would pass the length check
        // below and slice out of bounds).
        if n.checked_add(2 + 9).is_none() {
            return Err(self.line_error("n", format!("{n} is not a beam count a line can hold")));
        }
        // After the ranges: x y theta odom_x odom_y odom_theta timestamp, and
        // (in logs written after 2003) host logger_timestamp.
        let trailing = words.len().saturating_sub(2 + n);
        if words.len() < 2 + n || !(trailing == 7 || trailing == 9) {
            let found = words.len().saturating_sub(2);
            let problem = format!(
                "n = {n} does not match the line: {found} fields follow n, expected {} or {} ({n} ranges + pose, odometry, timestamp[, host, logger_timestamp])",
                n + 7,
                n + 9
            );
            // Name the first field that is missing when the line is short.
            let field = if words.len() < 2 + n {
                format!("range[{}]", words.len() - 2)
            } else if trailing < 7 {
                [
                    "x",
                    "y",
                    "theta",
                    "odom_x",
                    "odom_y",
                    "odom_theta",
                    "timestamp",
                ][trailing]
                    .to_string()
            } else if trailing == 8 {
                "logger_timestamp".to_string()
            } else {
                "n".to_string()
            };
            return Err(self.line_error(field, problem));
        }
        let number = |field: &str, word: &str| -> Result<f64, RecordingError> {
            word.parse::<f64>()
                .map_err(|_| self.line_error(field, format!("`{word}` is not a number")))
        };
        let mut ranges = Vec::with_capacity(n);
        for (i, w) in words[2..2 + n].iter().enumerate() {
            let r = number(&format!("range[{i}]"), w)?;
            ranges.push(r as f32);
        }
        let tail = &words[2 + n..];
        let x = number("x", tail[0])?;
        let y = number("y", tail[1])?;
        let theta = number("theta", tail[2])?;
        let pose = Pose2::new(x, y, theta);
        if !pose.is_finite() {
            return Err(self.line_error("x y theta", "pose is not finite"));
        }
        // Odometry is not needed for the scan: kept when it reads, for
        // whoever wants the robot's raw pose (`odometry`).
        let odom = |i: usize| tail[i].parse::<f64>().ok();
        let odometry = match (odom(3), odom(4), odom(5)) {
            (Some(x), Some(y), Some(theta)) => {
                Some(Pose2::new(x, y, theta)).filter(Pose2::is_finite)
            }
            _ => None,
        };
        let t = number("timestamp", tail[6])?;
        if trailing == 9 {
            number("logger_timestamp", tail[8])?;
        }
        let next = self
            .last_stamp_ns
            .map_or(0, |last| last.saturating_add(REPAIR_PERIOD_NS));
        let stamp_ns = match self.timestamps {
            CarmenTimestamps::Index => self.scans.saturating_mul(REPAIR_PERIOD_NS),
            CarmenTimestamps::Log => {
                // Usable: a time in seconds (up to year 2540), not a wild
                // jump after the last usable one.
                let log_ns = (t.is_finite() && (0.0..1.8e10).contains(&t))
                    .then(|| (t * 1e9).round() as u64)
                    .filter(|&ns| {
                        self.last_log_ns
                            .is_none_or(|l| ns <= l.saturating_add(MAX_STAMP_JUMP_NS))
                    });
                match log_ns {
                    None => {
                        self.broken_stamps += 1;
                        next
                    }
                    Some(ns) => {
                        self.last_log_ns = Some(ns);
                        match self.last_stamp_ns {
                            Some(last) if ns <= last => {
                                self.repaired_stamps += 1;
                                next
                            }
                            _ => ns,
                        }
                    }
                }
            }
        };
        self.scans += 1;
        self.last_stamp_ns = Some(stamp_ns);
        self.odometry = odometry;
        let (angle_min, angle_increment) = self.params.beam_geometry(n);
        Ok(LaserScan {
            stamp_ns,
            frame_id: "laser".to_string(),
            angle_min,
            angle_increment,
            range_min: CARMEN_RANGE_MIN,
            range_max: CARMEN_RANGE_MAX,
            ranges,
            pose,
        })
    }
}

impl Iterator for CarmenReader {
    type Item = Result<LaserScan, RecordingError>;

    /// Next scan; after an error the iteration ends.
    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        loop {
            self.buf.clear();
            self.line_no += 1;
            // At most one byte past the bound is read: memory stays bounded
            // whatever the file holds.
            let bounded = (&mut *self.lines).take(MAX_LINE_BYTES as u64 + 1);
            match { bounded }.read_line(&mut self.buf) {
                Ok(0) => return None,
                Ok(n) if n > MAX_LINE_BYTES => {
                    self.failed = true;
                    return Some(Err(self.line_error(
                        "line",
                        format!(
                            "longer than {} bytes: not a CARMEN message (is this a log?)",
                            MAX_LINE_BYTES
                        ),
                    )));
                }
                Ok(_) => {}
                Err(e) => {
                    self.failed = true;
                    let problem = if e.kind() == std::io::ErrorKind::InvalidData {
                        format!("line {}: {e}", self.line_no)
                    } else {
                        e.to_string()
                    };
                    return Some(Err(RecordingError::io(
                        &self.path,
                        std::io::Error::new(e.kind(), problem),
                    )));
                }
            }
            let first_word = self.buf.split_ascii_whitespace().next();
            if first_word == Some("PARAM") {
                self.read_param();
            } else if first_word == Some("FLASER") {
                let scan = self.parse_flaser();
                if scan.is_err() {
                    self.failed = true;
                }
                return Some(scan);
            }
        }
    }
}

/// Reads every `FLASER` scan of a CARMEN log (plain or `.gz`) into memory.
pub fn read_carmen_log(path: &Path) -> Result<Recording, RecordingError> {
    let scans = CarmenReader::open(path)?.collect::<Result<Vec<_>, _>>()?;
    Ok(Recording { scans })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn read_str(text: &str) -> Result<Vec<LaserScan>, RecordingError> {
        CarmenReader::from_reader(
            Path::new("test.log"),
            std::io::Cursor::new(text.to_string()),
        )
        .collect()
    }

    fn flaser(n: usize, t: f64) -> String {
        let ranges: Vec<String> = (0..n)
            .map(|i| format!("{}", 1.0 + i as f64 * 0.01))
            .collect();
        format!(
            "FLASER {n} {} 1.5 -2.0 0.25 0 0 0 {t} host {t}\n",
            ranges.join(" ")
        )
    }

    #[test]
    fn broken_stamps_are_replaced_from_the_line_order() {
        // Negative at first, then usable, then a wrapped counter, then usable again.
        let text = [-0.446, -0.3, 10.0, 10.1, 4.29497e9, 10.3, f64::NAN, 10.5]
            .iter()
            .map(|&t| flaser(3, t))
            .collect::<String>()
            .replace("NaN", "nan");
        let mut r =
            CarmenReader::from_reader(Path::new("mit.log"), std::io::Cursor::new(text.clone()));
        let stamps: Vec<u64> = r.by_ref().map(|s| s.unwrap().stamp_ns).collect();
        let s = |x: f64| (x * 1e9) as u64;
        assert_eq!(
            stamps,
            [
                0,
                s(0.1),
                s(10.0),
                s(10.1),
                s(10.2),
                s(10.3),
                s(10.4),
                s(10.5)
            ]
        );
        assert_eq!(r.broken_stamps(), 4);
        assert_eq!(r.repaired_stamps(), 0);
        // By line order alone.
        let r = CarmenReader::from_reader(Path::new("mit.log"), std::io::Cursor::new(text))
            .with_timestamps(CarmenTimestamps::Index);
        let stamps: Vec<u64> = r.map(|s| s.unwrap().stamp_ns).collect();
        assert_eq!(
            stamps,
            (0..8).map(|k| k * REPAIR_PERIOD_NS).collect::<Vec<_>>()
        );
    }

    #[test]
    fn a_line_longer_than_the_bound_is_an_error_not_an_allocation() {
        let mut text = flaser(3, 1.0);
        text.push_str(&"9".repeat(MAX_LINE_BYTES + 10));
        text.push('\n');
        text.push_str(&flaser(3, 2.0));
        let mut r = CarmenReader::from_reader(Path::new("long.log"), std::io::Cursor::new(text));
        assert!(r.next().unwrap().is_ok());
        let e = r.next().unwrap().unwrap_err().to_string();
        assert!(
            e.contains("long.log:2:") && e.contains("longer than 1048576 bytes"),
            "{e}"
        );
        assert!(r.next().is_none(), "the iteration ends at the error");
        // A line of exactly the bound (newline included) is still read.
        let mut ok = flaser(3, 1.0);
        ok.push_str(&"#".repeat(MAX_LINE_BYTES - 1));
        ok.push('\n');
        ok.push_str(&flaser(3, 2.0));
        assert_eq!(read_str(&ok).unwrap().len(), 2);
    }

    #[test]
    fn reads_scan_fields_and_skips_other_lines() {
        let text = format!(
            "# comment\nODOM 0 0 0 0 0 0 1.0 h 1.0\n{}NEFF 30\n{}",
            flaser(180, 2.5),
            flaser(180, 3.0)
        );
        let scans = read_str(&text).unwrap();
        assert_eq!(scans.len(), 2);
        let s = &scans[0];
        assert_eq!(s.ranges.len(), 180);
        assert_eq!(s.stamp_ns, 2_500_000_000);
        assert_eq!(s.frame_id, "laser");
        assert_eq!(s.pose, Pose2::new(1.5, -2.0, 0.25));
        assert!((s.angle_min + std::f32::consts::FRAC_PI_2).abs() < 1e-6);
        assert!((s.angle_increment - 1f32.to_radians()).abs() < 1e-7);
        assert!((s.ranges[1] - 1.01).abs() < 1e-6);
    }

    #[test]
    fn beam_geometry_follows_carmen_conventions() {
        let p = CarmenLaserParams::default();
        let deg = |a: f32| a.to_degrees();
        let (min, inc) = p.beam_geometry(181);
        assert!((deg(min) + 90.0).abs() < 1e-4 && (deg(inc) - 1.0).abs() < 1e-4);
        assert!((deg(min + 180.0 * inc) - 90.0).abs() < 1e-3);
        let (_, inc) = p.beam_geometry(360);
        assert!((deg(inc) - 0.5).abs() < 1e-4);
        let (_, inc) = p.beam_geometry(361);
        assert!((deg(inc) - 0.5).abs() < 1e-4);
        let (_, inc) = p.beam_geometry(90);
        assert!((deg(inc) - 180.0 / 89.0).abs() < 1e-3);
        let with_params = CarmenLaserParams {
            fov: Some(std::f64::consts::PI / 2.0),
            resolution_deg: Some(0.5),
            ..Default::default()
        };
        let (min, inc) = with_params.beam_geometry(181);
        assert!((deg(min) + 45.0).abs() < 1e-4 && (deg(inc) - 0.5).abs() < 1e-4);
    }

    #[test]
    fn resolution_param_is_used() {
        let text = format!(
            "PARAM laser_front_laser_resolution 0.5 nohost 0\n{}",
            flaser(100, 1.0)
        );
        let scans = read_str(&text).unwrap();
        assert!((scans[0].angle_increment.to_degrees() - 0.5).abs() < 1e-4);
    }

    #[test]
    fn max_range_readings_are_invalid() {
        let scans = read_str(&flaser(180, 1.0)).unwrap();
        let s = &scans[0];
        assert!(!s.is_valid_range(81.83));
        assert!(!s.is_valid_range(81.91));
        assert!(!s.is_valid_range(0.0));
        assert!(s.is_valid_range(12.5));
    }

    #[test]
    fn non_increasing_stamps_are_repaired() {
        let text = format!("{}{}{}", flaser(10, 0.0), flaser(10, 0.0), flaser(10, 0.0));
        let mut reader = CarmenReader::from_reader(Path::new("t.log"), std::io::Cursor::new(text));
        let stamps: Vec<u64> = reader.by_ref().map(|s| s.unwrap().stamp_ns).collect();
        assert_eq!(stamps, vec![0, REPAIR_PERIOD_NS, 2 * REPAIR_PERIOD_NS]);
        assert_eq!(reader.repaired_stamps(), 2);
    }

    #[test]
    fn old_lines_without_host_are_accepted() {
        let text = "FLASER 3 1 2 3 0.5 0.5 0 0 0 0 7.0\n";
        let scans = read_str(text).unwrap();
        assert_eq!(scans[0].stamp_ns, 7_000_000_000);
    }

    fn expect_line_error(text: &str, line: usize, field: &str) -> String {
        match read_str(text) {
            Err(e @ RecordingError::CarmenLine { .. }) => {
                let RecordingError::CarmenLine {
                    line: l, field: f, ..
                } = &e
                else {
                    unreachable!()
                };
                assert_eq!((*l, f.as_str()), (line, field), "{e}");
                let msg = e.to_string();
                assert!(msg.starts_with("test.log:"), "{msg}");
                msg
            }
            other => panic!("expected a line error, got {other:?}"),
        }
    }

    #[test]
    fn count_mismatch_is_an_error_naming_the_line() {
        let good = flaser(5, 1.0);
        let bad = good.replacen("FLASER 5", "FLASER 6", 1);
        let msg = expect_line_error(&format!("{good}{bad}"), 2, "logger_timestamp");
        assert!(msg.contains("n = 6 does not match"), "{msg}");
        let short = "FLASER 5 1 2 3\n";
        expect_line_error(short, 1, "range[3]");
        let no_n = "FLASER\n";
        expect_line_error(no_n, 1, "n");
        // No beams, and counts so large that `2 + n` wraps (found by fuzzing:
        // it used to slice out of bounds).
        // A field of view or resolution beyond a full turn is ignored.
        let scans = read_str(&format!(
            "PARAM laser_front_laser_fov 1e308\nPARAM laser_front_laser_resolution 1e300\n{}",
            flaser(5, 1.0)
        ))
        .unwrap();
        let expected = CarmenLaserParams::default().beam_geometry(5);
        assert_eq!((scans[0].angle_min, scans[0].angle_increment), expected);
        let msg = expect_line_error("FLASER 0 1 2 3 4 5 6 7\n", 1, "n");
        assert!(msg.contains("at least one beam"), "{msg}");
        expect_line_error("FLASER 18446744073709551615 1 2 3 4 5 6\n", 1, "n");
        expect_line_error("FLASER 18446744073709551614 1 2 3 4 5 6 7\n", 1, "n");
    }

    #[test]
    fn non_numbers_are_errors_naming_the_field() {
        let bad = flaser(5, 1.0).replacen(" 1.02 ", " 1.o2 ", 1);
        let msg = expect_line_error(&bad, 1, "range[2]");
        assert!(msg.contains("`1.o2` is not a number"), "{msg}");
        let bad_n = "FLASER five 1 2\n";
        expect_line_error(bad_n, 1, "n");
        let bad_time = flaser(5, 1.0).replacen(" 0 0 0 1 host", " 0 0 0 x host", 1);
        expect_line_error(&bad_time, 1, "timestamp");
        let nan_pose = flaser(5, 1.0).replacen(" 1.5 -2.0 ", " nan -2.0 ", 1);
        expect_line_error(&nan_pose, 1, "x y theta");
    }

    #[test]
    fn reads_gzipped_file_and_reports_missing_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("small.log.gz");
        let mut gz = flate2::write::GzEncoder::new(
            File::create(&path).unwrap(),
            flate2::Compression::fast(),
        );
        gz.write_all(format!("{}{}", flaser(4, 1.0), flaser(4, 2.0)).as_bytes())
            .unwrap();
        gz.finish().unwrap();
        assert_eq!(read_carmen_log(&path).unwrap().scans.len(), 2);
        let missing = dir.path().join("missing.log");
        let err = read_carmen_log(&missing).unwrap_err();
        assert!(matches!(err, RecordingError::Io { .. }));
        assert!(err.to_string().contains("missing.log"));
    }
}

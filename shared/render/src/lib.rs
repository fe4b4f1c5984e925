//! render: pictures of lintel's segment maps.
//!
//! A [`MapPicture`] collects segments, each with a [`Paint`] (its label, or
//! an evaluation verdict), optional faint scan points, a title and a
//! subtitle, and draws them as SVG ([`MapPicture::to_svg`]) or PNG
//! ([`MapPicture::write_png`]): map frame with y up and equal aspect,
//! colour-blind-safe colours (Okabe–Ito) with doors drawn thicker, a legend
//! with a count per paint, and a scale bar of a round length in metres.
//!
//! The PNG is rasterised directly with tiny-skia, so a million segments stay
//! fast; only the text overlay goes through resvg, with the system's fonts
//! (Debian: `fonts-dejavu-core`). Without any font the PNG is drawn without
//! its text, see [`fonts_available`].

mod layout;
mod raster;
mod svg;

use geometry::{Label, Point2, Segment};
use std::path::{Path, PathBuf};

pub use raster::fonts_available;

/// How one segment is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Paint {
    /// A classified segment: door, wall or other.
    Label(Label),
    /// A segment not (yet) classified.
    Unlabelled,
    /// Evaluation against ground truth: the label is right...
    Correct,
    /// ...wrong...
    Wrong,
    /// ...or could not be decided (e.g. a credal interval that does not
    /// single out one label).
    Indeterminate,
}

impl Paint {
    /// Every paint, in legend order.
    pub const ALL: [Paint; 7] = [
        Paint::Label(Label::Door),
        Paint::Label(Label::Wall),
        Paint::Label(Label::Other),
        Paint::Unlabelled,
        Paint::Correct,
        Paint::Wrong,
        Paint::Indeterminate,
    ];

    /// Position in [`Paint::ALL`].
    pub fn index(self) -> usize {
        match self {
            Paint::Label(Label::Door) => 0,
            Paint::Label(Label::Wall) => 1,
            Paint::Label(Label::Other) => 2,
            Paint::Unlabelled => 3,
            Paint::Correct => 4,
            Paint::Wrong => 5,
            Paint::Indeterminate => 6,
        }
    }

    /// The word in the legend (and the SVG class, prefixed `paint-`).
    pub fn name(self) -> &'static str {
        match self {
            Paint::Label(l) => l.as_str(),
            Paint::Unlabelled => "unlabelled",
            Paint::Correct => "correct",
            Paint::Wrong => "wrong",
            Paint::Indeterminate => "indeterminate",
        }
    }

    /// The stroke colour as `[r, g, b]` (Okabe–Ito, safe for the common
    /// colour-vision deficiencies; doors and wrong labels in vermillion).
    pub fn rgb(self) -> [u8; 3] {
        match self {
            Paint::Label(Label::Door) => [0xD5, 0x5E, 0x00], // vermillion
            Paint::Label(Label::Wall) => [0x00, 0x72, 0xB2], // blue
            Paint::Label(Label::Other) => [0x00, 0x9E, 0x73], // bluish green
            Paint::Unlabelled => [0x88, 0x88, 0x88],         // grey
            Paint::Correct => [0x00, 0x72, 0xB2],            // blue
            Paint::Wrong => [0xD5, 0x5E, 0x00],              // vermillion
            Paint::Indeterminate => [0xE6, 0x9F, 0x00],      // orange
        }
    }

    /// `#rrggbb`.
    pub fn hex(self) -> String {
        let [r, g, b] = self.rgb();
        format!("#{r:02x}{g:02x}{b:02x}")
    }

    /// Stroke width relative to a wall's: doors and wrong labels must pop out.
    pub fn width_factor(self) -> f64 {
        match self {
            Paint::Label(Label::Door) | Paint::Wrong => 2.6,
            Paint::Indeterminate => 1.8,
            _ => 1.0,
        }
    }

    /// Drawing order: the thick, important strokes last, on top.
    pub(crate) fn z(self) -> u8 {
        match self {
            Paint::Unlabelled => 0,
            Paint::Label(Label::Other) => 1,
            Paint::Label(Label::Wall) | Paint::Correct => 2,
            Paint::Indeterminate => 3,
            Paint::Label(Label::Door) | Paint::Wrong => 4,
        }
    }
}

/// Why a picture could not be written.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("cannot write {}: {error}", path.display())]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("a PNG must be {min} to {max} pixels wide, not {width}")]
    BadWidth { width: u32, min: u32, max: u32 },
    #[error("a {width}×{height} PNG is too large to allocate")]
    TooLarge { width: u32, height: u32 },
    #[error("cannot encode the PNG {}: {message}", path.display())]
    Encode { path: PathBuf, message: String },
}

/// A picture of a segment map, built up then drawn as SVG or PNG.
#[derive(Debug, Clone)]
pub struct MapPicture {
    title: String,
    subtitle: Option<String>,
    /// Segment endpoints, in map units, with their paint.
    segments: Vec<(Segment, Paint)>,
    points: Vec<Point2<f64>>,
    metres_per_unit: f64,
    /// Segments or points with a non-finite coordinate, left out.
    skipped: usize,
}

impl MapPicture {
    pub fn new(title: impl Into<String>) -> Self {
        MapPicture {
            title: title.into(),
            subtitle: None,
            segments: Vec::new(),
            points: Vec::new(),
            metres_per_unit: 1.0,
            skipped: 0,
        }
    }

    /// Add one segment (a segment with a NaN or infinite coordinate is
    /// left out and counted in [`MapPicture::skipped`]).
    pub fn add_segment(&mut self, s: Segment, paint: Paint) {
        if s.is_finite() {
            self.segments.push((s, paint));
        } else {
            self.skipped += 1;
        }
    }

    /// Faint scan points drawn behind the segments.
    pub fn add_points(&mut self, pts: &[Point2<f64>]) {
        let before = self.points.len();
        self.points
            .extend(pts.iter().filter(|p| p.x.is_finite() && p.y.is_finite()));
        self.skipped += pts.len() - (self.points.len() - before);
    }

    /// The line under the title, e.g. "412 segments · 3 partitions · 98.1% accuracy".
    pub fn subtitle(&mut self, text: impl Into<String>) {
        self.subtitle = Some(text.into());
    }

    /// How many metres one coordinate unit is (default 1: coordinates in
    /// metres). The radish-rm maps use units of about 10 m.
    pub fn metres_per_unit(&mut self, metres: f64) {
        if metres.is_finite() && metres > 0.0 {
            self.metres_per_unit = metres;
        }
    }

    /// Number of segments of each paint, indexed like [`Paint::ALL`].
    pub fn counts(&self) -> [usize; 7] {
        let mut c = [0; 7];
        for (_, p) in &self.segments {
            c[p.index()] += 1;
        }
        c
    }

    pub fn segment_count(&self) -> usize {
        self.segments.len()
    }

    /// Segments and points left out for non-finite coordinates.
    pub fn skipped(&self) -> usize {
        self.skipped
    }

    /// The whole picture as a standalone SVG document (1200 px wide).
    pub fn to_svg(&self) -> String {
        svg::document(self, &layout::Layout::new(self, svg::SVG_WIDTH))
    }

    pub fn write_svg(&self, path: &Path) -> Result<(), RenderError> {
        // Whole or absent: a full disk never leaves half a picture.
        whole_file::write(path, self.to_svg().as_bytes()).map_err(|e| RenderError::Io {
            path: path.to_path_buf(),
            error: e.error,
        })
    }

    /// Draw the picture `width_px` pixels wide (the height follows from the
    /// map's aspect) and write it as PNG.
    pub fn write_png(&self, path: &Path, width_px: u32) -> Result<(), RenderError> {
        let bytes = self.to_png(width_px).map_err(|e| match e {
            RenderError::Encode { message, .. } => RenderError::Encode {
                path: path.to_path_buf(),
                message,
            },
            other => other,
        })?;
        whole_file::write(path, &bytes).map_err(|e| RenderError::Io {
            path: path.to_path_buf(),
            error: e.error,
        })
    }

    /// As [`MapPicture::write_png`], returning the PNG bytes.
    pub fn to_png(&self, width_px: u32) -> Result<Vec<u8>, RenderError> {
        raster::png(self, width_px)
    }
}

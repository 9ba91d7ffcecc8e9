//! Pictures for reports: line charts of planning curves and images of objects with their grasps.
//!
//! - [`plot`]: a small line-chart model ([`plot::Figure`] of [`plot::Series`], each with an
//!   optional standard-error band), rendered to SVG text or to PNG bytes of the same layout,
//!   alone or as a grid of small multiples ([`plot::grid_to_svg`], [`plot::grid_to_png`]). It is
//!   made for plots like Fig. 5 of the Dex-Net 1.0 paper: normalised P_F against iteration for
//!   the uniform, Thompson and Dex-Net policies.
//! - [`picture`]: a ray-cast, Lambert-shaded image of a mesh from a fixed oblique camera with
//!   its grasps drawn on top, best green to worst red, as RGB PNG bytes.
//!
//! Both backends share one list of drawing primitives (`canvas`), so the SVG and the PNG of a
//! figure have the same layout. Rasterising uses `tiny-skia` (anti-aliased strokes, fills and
//! dashes) and the `png` crate; text in PNGs is drawn from the pre-rasterised Noto Sans Mono
//! glyphs that `noto-sans-mono-bitmap` ships, so no system font is needed. SVG text names the
//! same monospace face, falling back to the viewer's `monospace`, and is laid out with the
//! same character advance.
//!
//! Nothing here panics on bad input: non-finite points are skipped (they break a line), and
//! a zero or oversized image, or a mesh with nothing to draw, is a [`VizError`].

pub(crate) mod canvas;
pub mod picture;
pub mod plot;

use std::fmt;

/// Largest image side accepted, in pixels.
pub const MAX_SIDE: u32 = 16_384;
/// Largest image area accepted, in pixels.
pub const MAX_PIXELS: u64 = 64 << 20;

/// Why a picture could not be made.
#[derive(Clone, Debug, PartialEq)]
pub enum VizError {
    /// The requested image is empty, larger than [`MAX_SIDE`] / [`MAX_PIXELS`], or too small
    /// for the layout (e.g. no room for a plot area).
    ImageSize { width: u32, height: u32, why: &'static str },
    /// The input cannot be drawn (e.g. a mesh with no valid face).
    Input(String),
    /// The PNG encoder failed.
    Png(String),
}

impl fmt::Display for VizError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            VizError::ImageSize { width, height, why } => {
                write!(f, "image size {width}x{height}: {why}")
            }
            VizError::Input(m) => write!(f, "cannot draw input: {m}"),
            VizError::Png(m) => write!(f, "PNG encoding failed: {m}"),
        }
    }
}

impl std::error::Error for VizError {}

/// Checks an image size against the limits above.
pub(crate) fn check_size(width: u32, height: u32) -> Result<(), VizError> {
    let why = if width == 0 || height == 0 {
        "zero-sized"
    } else if width > MAX_SIDE || height > MAX_SIDE || width as u64 * height as u64 > MAX_PIXELS {
        "too large"
    } else {
        return Ok(());
    };
    Err(VizError::ImageSize { width, height, why })
}

/// An sRGB colour.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Rgb(pub u8, pub u8, pub u8);

impl Rgb {
    pub const BLACK: Rgb = Rgb(0, 0, 0);
    pub const WHITE: Rgb = Rgb(255, 255, 255);
    /// Matplotlib's "tab10" blue, orange, green, red, purple: distinct and colour-blind tolerable.
    pub const BLUE: Rgb = Rgb(31, 119, 180);
    pub const ORANGE: Rgb = Rgb(255, 127, 14);
    pub const GREEN: Rgb = Rgb(44, 160, 44);
    pub const RED: Rgb = Rgb(214, 39, 40);
    pub const PURPLE: Rgb = Rgb(148, 103, 189);
    pub const GREY: Rgb = Rgb(127, 127, 127);

    /// `#rrggbb`.
    pub fn hex(self) -> String {
        format!("#{:02x}{:02x}{:02x}", self.0, self.1, self.2)
    }

    /// Linear interpolation in sRGB, `t` clamped to 0..1.
    pub fn lerp(self, other: Rgb, t: f64) -> Rgb {
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
        let m = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * t).round() as u8;
        Rgb(m(self.0, other.0), m(self.1, other.1), m(self.2, other.2))
    }
}

/// A default series palette (tab10 order).
pub const PALETTE: [Rgb; 6] =
    [Rgb::BLUE, Rgb::ORANGE, Rgb::GREEN, Rgb::RED, Rgb::PURPLE, Rgb::GREY];

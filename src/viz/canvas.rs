//! Drawing primitives in pixel coordinates (origin top left, y down) and their two backends:
//! SVG text and a `tiny-skia` raster, plus RGB PNG encoding and bitmap text.
//!
//! Text is drawn from `noto-sans-mono-bitmap`'s pre-rasterised glyphs (Noto Sans Mono, SIL OFL,
//! [`GLYPH_H`] pixels per line, [`GLYPH_W`] per character). SVG text asks for the same face at
//! the font size whose monospace advance is [`GLYPH_W`], so layouts measured here fit both.

use std::fmt::Write as _;

use noto_sans_mono_bitmap::{FontWeight, RasterHeight, get_raster, get_raster_width};
use tiny_skia::{
    FillRule, LineCap, LineJoin, Mask, Paint, PathBuilder, Pixmap, PremultipliedColorU8, Rect,
    Stroke, StrokeDash, Transform,
};

use super::{Rgb, VizError, check_size};

/// Height of a text line in pixels (ascender to descender).
pub(crate) const GLYPH_H: f64 = 16.0;
/// Advance of one character in pixels.
pub(crate) const GLYPH_W: f64 = get_raster_width(FontWeight::Regular, RasterHeight::Size16) as f64;
/// SVG font size with a monospace advance (0.6 em) of [`GLYPH_W`].
const SVG_FONT_SIZE: f64 = GLYPH_W / 0.6;
/// Coordinates are clamped this far outside the image so huge values stay finite for the
/// rasteriser; lines leaving the view keep their visible direction to well under a pixel.
const FAR: f64 = 1e5;

/// Width of `text` in pixels.
pub(crate) fn text_width(text: &str) -> f64 {
    text.chars().count() as f64 * GLYPH_W
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Anchor {
    Start,
    Middle,
    End,
}

/// An axis-aligned clip rectangle `(x, y, w, h)`.
pub(crate) type Clip = (f64, f64, f64, f64);

#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Line {
    /// Polylines; each needs two points or more to show.
    pub subpaths: Vec<Vec<(f64, f64)>>,
    pub color: Rgb,
    pub width: f64,
    pub opacity: f64,
    /// Dash and gap lengths.
    pub dash: Option<(f64, f64)>,
    pub clip: Option<Clip>,
    /// SVG `class` attribute ("" for none).
    pub class: &'static str,
}

#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Prim {
    Line(Line),
    /// Closed polygons filled with the non-zero rule.
    Fill {
        polygons: Vec<Vec<(f64, f64)>>,
        color: Rgb,
        opacity: f64,
        clip: Option<Clip>,
        class: &'static str,
    },
    Rect {
        x: f64,
        y: f64,
        w: f64,
        h: f64,
        fill: Option<Rgb>,
        stroke: Option<(Rgb, f64)>,
    },
    Circle {
        cx: f64,
        cy: f64,
        r: f64,
        fill: Option<(Rgb, f64)>,
        stroke: Option<(Rgb, f64, f64)>,
    },
    /// Text centred vertically on `y`; `up` turns it a quarter counter-clockwise (reading
    /// upwards) about `(x, y)`.
    Text {
        x: f64,
        y: f64,
        text: String,
        anchor: Anchor,
        bold: bool,
        color: Rgb,
        up: bool,
    },
}

impl Prim {
    pub(crate) fn line(subpaths: Vec<Vec<(f64, f64)>>, color: Rgb, width: f64) -> Prim {
        Prim::Line(Line { subpaths, color, width, opacity: 1.0, dash: None, clip: None, class: "" })
    }

    pub(crate) fn segment(a: (f64, f64), b: (f64, f64), color: Rgb, width: f64) -> Prim {
        Prim::line(vec![vec![a, b]], color, width)
    }

    pub(crate) fn text(
        x: f64,
        y: f64,
        text: impl Into<String>,
        anchor: Anchor,
        color: Rgb,
    ) -> Prim {
        Prim::Text { x, y, text: text.into(), anchor, bold: false, color, up: false }
    }
}

/// `v` clamped to the drawable range; NaN (never produced by the layouts here) becomes 0.
#[inline]
fn fin(v: f64) -> f64 {
    if v.is_nan() { 0.0 } else { v.clamp(-FAR, FAR) }
}

/// Shortest decimal for SVG coordinates: two decimals, trailing zeros dropped.
fn num(v: f64) -> String {
    let mut s = format!("{:.2}", fin(v));
    if s.contains('.') {
        while s.ends_with('0') {
            s.pop();
        }
        if s.ends_with('.') {
            s.pop();
        }
    }
    if s == "-0" { "0".into() } else { s }
}

fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            // XML 1.0 forbids most control characters even as references.
            c if (c as u32) < 0x20 && c != '\t' && c != '\n' && c != '\r' => out.push(' '),
            c => out.push(c),
        }
    }
    out
}

fn path_data(subpaths: &[Vec<(f64, f64)>], close: bool) -> String {
    let mut d = String::new();
    for sp in subpaths.iter().filter(|sp| sp.len() >= 2) {
        for (i, &(x, y)) in sp.iter().enumerate() {
            let _ = write!(d, "{}{} {}", if i == 0 { "M" } else { "L" }, num(x), num(y));
        }
        if close {
            d.push('Z');
        }
    }
    d
}

/// The SVG document for `prims` on a `width x height` canvas with background `bg`.
pub(crate) fn to_svg(width: u32, height: u32, bg: Rgb, prims: &[Prim]) -> String {
    let mut clips: Vec<Clip> = Vec::new();
    let clip_id = |c: &Option<Clip>, clips: &mut Vec<Clip>| -> Option<usize> {
        let c = (*c)?;
        Some(clips.iter().position(|k| *k == c).unwrap_or_else(|| {
            clips.push(c);
            clips.len() - 1
        }))
    };
    let mut body = String::new();
    for p in prims {
        match p {
            Prim::Line(l) => {
                let d = path_data(&l.subpaths, false);
                // A classed path stays even when empty, so each series has its path.
                if d.is_empty() && l.class.is_empty() {
                    continue;
                }
                let _ = write!(body, "<path");
                if !l.class.is_empty() {
                    let _ = write!(body, " class=\"{}\"", l.class);
                }
                let _ = write!(
                    body,
                    " d=\"{d}\" fill=\"none\" stroke=\"{}\" stroke-width=\"{}\" stroke-linejoin=\"round\" stroke-linecap=\"round\"",
                    l.color.hex(),
                    num(l.width)
                );
                if l.opacity < 1.0 {
                    let _ = write!(body, " stroke-opacity=\"{}\"", num(l.opacity));
                }
                if let Some((a, b)) = l.dash {
                    let _ = write!(body, " stroke-dasharray=\"{} {}\"", num(a), num(b));
                }
                if let Some(i) = clip_id(&l.clip, &mut clips) {
                    let _ = write!(body, " clip-path=\"url(#clip{i})\"");
                }
                body.push_str("/>\n");
            }
            Prim::Fill { polygons, color, opacity, clip, class } => {
                let d = path_data(polygons, true);
                if d.is_empty() {
                    continue;
                }
                let _ = write!(body, "<path");
                if !class.is_empty() {
                    let _ = write!(body, " class=\"{class}\"");
                }
                let _ = write!(
                    body,
                    " d=\"{d}\" fill=\"{}\" fill-opacity=\"{}\" stroke=\"none\"",
                    color.hex(),
                    num(*opacity)
                );
                if let Some(i) = clip_id(clip, &mut clips) {
                    let _ = write!(body, " clip-path=\"url(#clip{i})\"");
                }
                body.push_str("/>\n");
            }
            Prim::Rect { x, y, w, h, fill, stroke } => {
                let _ = write!(
                    body,
                    "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\"",
                    num(*x),
                    num(*y),
                    num(*w),
                    num(*h)
                );
                match fill {
                    Some(c) => {
                        let _ = write!(body, " fill=\"{}\"", c.hex());
                    }
                    None => body.push_str(" fill=\"none\""),
                }
                if let Some((c, sw)) = stroke {
                    let _ = write!(body, " stroke=\"{}\" stroke-width=\"{}\"", c.hex(), num(*sw));
                }
                body.push_str("/>\n");
            }
            Prim::Circle { cx, cy, r, fill, stroke } => {
                let _ = write!(
                    body,
                    "<circle cx=\"{}\" cy=\"{}\" r=\"{}\"",
                    num(*cx),
                    num(*cy),
                    num(*r)
                );
                match fill {
                    Some((c, o)) => {
                        let _ = write!(body, " fill=\"{}\" fill-opacity=\"{}\"", c.hex(), num(*o));
                    }
                    None => body.push_str(" fill=\"none\""),
                }
                if let Some((c, sw, o)) = stroke {
                    let _ = write!(
                        body,
                        " stroke=\"{}\" stroke-width=\"{}\" stroke-opacity=\"{}\"",
                        c.hex(),
                        num(*sw),
                        num(*o)
                    );
                }
                body.push_str("/>\n");
            }
            Prim::Text { x, y, text, anchor, bold, color, up } => {
                let anchor = match anchor {
                    Anchor::Start => "start",
                    Anchor::Middle => "middle",
                    Anchor::End => "end",
                };
                // Baseline about 0.35 em below the centre line for Latin text.
                let base = 0.35 * SVG_FONT_SIZE;
                let (tx, ty) = if *up { (*x + base, *y) } else { (*x, *y + base) };
                let _ = write!(
                    body,
                    "<text x=\"{}\" y=\"{}\" text-anchor=\"{anchor}\" fill=\"{}\"",
                    num(tx),
                    num(ty),
                    color.hex()
                );
                if *bold {
                    body.push_str(" font-weight=\"bold\"");
                }
                if *up {
                    let _ = write!(body, " transform=\"rotate(-90 {} {})\"", num(tx), num(ty));
                }
                let _ = writeln!(body, ">{}</text>", escape(text));
            }
        }
    }
    let mut out = String::with_capacity(body.len() + 512);
    let _ = writeln!(
        out,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width}\" height=\"{height}\" viewBox=\"0 0 {width} {height}\" \
         font-family=\"'Noto Sans Mono', 'DejaVu Sans Mono', monospace\" font-size=\"{}\">",
        num(SVG_FONT_SIZE)
    );
    if !clips.is_empty() {
        out.push_str("<defs>\n");
        for (i, (x, y, w, h)) in clips.iter().enumerate() {
            let _ = writeln!(
                out,
                "<clipPath id=\"clip{i}\"><rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\"/></clipPath>",
                num(*x),
                num(*y),
                num(*w),
                num(*h)
            );
        }
        out.push_str("</defs>\n");
    }
    let _ = writeln!(out, "<rect width=\"{width}\" height=\"{height}\" fill=\"{}\"/>", bg.hex());
    out.push_str(&body);
    out.push_str("</svg>\n");
    out
}

/// A new opaque pixmap filled with `bg`.
pub(crate) fn pixmap(width: u32, height: u32, bg: Rgb) -> Result<Pixmap, VizError> {
    check_size(width, height)?;
    let mut pm = Pixmap::new(width, height).ok_or(VizError::ImageSize {
        width,
        height,
        why: "too large",
    })?;
    pm.fill(tiny_skia::Color::from_rgba8(bg.0, bg.1, bg.2, 255));
    Ok(pm)
}

fn paint(color: Rgb, opacity: f64) -> Paint<'static> {
    let a = (opacity.clamp(0.0, 1.0) * 255.0).round() as u8;
    let mut p = Paint::default();
    p.set_color_rgba8(color.0, color.1, color.2, a);
    p.anti_alias = true;
    p
}

fn build_path(subpaths: &[Vec<(f64, f64)>], close: bool) -> Option<tiny_skia::Path> {
    let mut pb = PathBuilder::new();
    for sp in subpaths.iter().filter(|sp| sp.len() >= 2) {
        pb.move_to(fin(sp[0].0) as f32, fin(sp[0].1) as f32);
        for &(x, y) in &sp[1..] {
            pb.line_to(fin(x) as f32, fin(y) as f32);
        }
        if close {
            pb.close();
        }
    }
    pb.finish()
}

fn clip_mask(pm: &Pixmap, clip: &Option<Clip>, cache: &mut Vec<(Clip, Mask)>) -> Option<usize> {
    let c = (*clip)?;
    if let Some(i) = cache.iter().position(|(k, _)| *k == c) {
        return Some(i);
    }
    let mut mask = Mask::new(pm.width(), pm.height())?;
    let rect = Rect::from_xywh(c.0 as f32, c.1 as f32, c.2.max(0.0) as f32, c.3.max(0.0) as f32)?;
    mask.fill_path(&PathBuilder::from_rect(rect), FillRule::Winding, false, Transform::identity());
    cache.push((c, mask));
    Some(cache.len() - 1)
}

/// Draws `prims` onto `pm` in order. Degenerate primitives are skipped.
pub(crate) fn rasterize(pm: &mut Pixmap, prims: &[Prim]) {
    let mut masks: Vec<(Clip, Mask)> = Vec::new();
    let id = Transform::identity();
    for p in prims {
        match p {
            Prim::Line(l) => {
                let Some(path) = build_path(&l.subpaths, false) else { continue };
                let mut stroke = Stroke {
                    width: l.width.max(0.0) as f32,
                    line_cap: LineCap::Round,
                    line_join: LineJoin::Round,
                    ..Stroke::default()
                };
                if let Some((a, b)) = l.dash {
                    stroke.dash = StrokeDash::new(vec![a as f32, b as f32], 0.0);
                    stroke.line_cap = LineCap::Butt;
                }
                let m = clip_mask(pm, &l.clip, &mut masks);
                pm.stroke_path(
                    &path,
                    &paint(l.color, l.opacity),
                    &stroke,
                    id,
                    m.map(|i| &masks[i].1),
                );
            }
            Prim::Fill { polygons, color, opacity, clip, .. } => {
                let Some(path) = build_path(polygons, true) else { continue };
                let m = clip_mask(pm, clip, &mut masks);
                pm.fill_path(
                    &path,
                    &paint(*color, *opacity),
                    FillRule::Winding,
                    id,
                    m.map(|i| &masks[i].1),
                );
            }
            Prim::Rect { x, y, w, h, fill, stroke } => {
                let Some(rect) =
                    Rect::from_xywh(fin(*x) as f32, fin(*y) as f32, fin(*w) as f32, fin(*h) as f32)
                else {
                    continue;
                };
                if let Some(c) = fill {
                    pm.fill_rect(rect, &paint(*c, 1.0), id, None);
                }
                if let Some((c, sw)) = stroke {
                    let stroke = Stroke { width: *sw as f32, ..Stroke::default() };
                    pm.stroke_path(
                        &PathBuilder::from_rect(rect),
                        &paint(*c, 1.0),
                        &stroke,
                        id,
                        None,
                    );
                }
            }
            Prim::Circle { cx, cy, r, fill, stroke } => {
                let Some(path) =
                    PathBuilder::from_circle(fin(*cx) as f32, fin(*cy) as f32, r.max(0.0) as f32)
                else {
                    continue;
                };
                if let Some((c, o)) = fill {
                    pm.fill_path(&path, &paint(*c, *o), FillRule::Winding, id, None);
                }
                if let Some((c, sw, o)) = stroke {
                    let stroke = Stroke { width: *sw as f32, ..Stroke::default() };
                    pm.stroke_path(&path, &paint(*c, *o), &stroke, id, None);
                }
            }
            Prim::Text { x, y, text, anchor, bold, color, up } => {
                draw_text(pm, *x, *y, text, *anchor, *bold, *color, *up)
            }
        }
    }
}

/// Blends bitmap text into `pm`; see [`Prim::Text`].
#[allow(clippy::too_many_arguments)]
fn draw_text(
    pm: &mut Pixmap,
    x: f64,
    y: f64,
    text: &str,
    anchor: Anchor,
    bold: bool,
    color: Rgb,
    up: bool,
) {
    let weight = if bold { FontWeight::Bold } else { FontWeight::Regular };
    let gw = get_raster_width(weight, RasterHeight::Size16);
    let len = text.chars().count() * gw;
    let start = match anchor {
        Anchor::Start => 0.0,
        Anchor::Middle => -(len as f64) / 2.0,
        Anchor::End => -(len as f64),
    };
    let (w, h) = (pm.width() as i64, pm.height() as i64);
    if !x.is_finite() || !y.is_finite() {
        return;
    }
    // Text-local pixel (tx along the text, ty down across it) of the glyph box's top left.
    let t0 = start.round() as i64;
    let top = (-GLYPH_H / 2.0).round() as i64;
    let (ox, oy) = (x.round() as i64, y.round() as i64);
    let pixels = pm.pixels_mut();
    for (k, c) in text.chars().enumerate() {
        let Some(g) = get_raster(c, weight, RasterHeight::Size16)
            .or_else(|| get_raster('?', weight, RasterHeight::Size16))
        else {
            continue;
        };
        for (gy, row) in g.rows().enumerate() {
            for (gx, &cov) in row.iter().enumerate() {
                if cov == 0 {
                    continue;
                }
                let tx = t0 + (k * gw + gx) as i64;
                let ty = top + gy as i64;
                let (px, py) = if up { (ox + ty, oy - tx) } else { (ox + tx, oy + ty) };
                if px < 0 || py < 0 || px >= w || py >= h {
                    continue;
                }
                let dst = &mut pixels[(py * w + px) as usize];
                *dst = blend(*dst, color, cov);
            }
        }
    }
}

/// Source-over of `color` with coverage `cov` onto a premultiplied pixel.
fn blend(dst: PremultipliedColorU8, color: Rgb, cov: u8) -> PremultipliedColorU8 {
    let a = cov as u32;
    let ia = 255 - a;
    let mix = |s: u8, d: u8| ((s as u32 * a + d as u32 * ia + 127) / 255) as u8;
    let out_a = ((a * 255 + dst.alpha() as u32 * ia + 127) / 255) as u8;
    let (r, g, b) = (mix(color.0, dst.red()), mix(color.1, dst.green()), mix(color.2, dst.blue()));
    // Premultiplied channels never exceed alpha; clamp away rounding so the constructor accepts them.
    PremultipliedColorU8::from_rgba(r.min(out_a), g.min(out_a), b.min(out_a), out_a).unwrap_or(dst)
}

/// The RGB bytes of an opaque pixmap (alpha is dropped; the backgrounds here are opaque).
pub(crate) fn rgb_bytes(pm: &Pixmap) -> Vec<u8> {
    let mut out = Vec::with_capacity(pm.pixels().len() * 3);
    for p in pm.pixels() {
        out.extend_from_slice(&[p.red(), p.green(), p.blue()]);
    }
    out
}

/// Encodes `rgb` (`width * height * 3` bytes) as an 8-bit RGB PNG.
pub(crate) fn encode_png(width: u32, height: u32, rgb: &[u8]) -> Result<Vec<u8>, VizError> {
    check_size(width, height)?;
    if rgb.len() as u64 != width as u64 * height as u64 * 3 {
        return Err(VizError::Input(format!(
            "{} bytes for a {width}x{height} RGB image",
            rgb.len()
        )));
    }
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, width, height);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc.write_header().map_err(|e| VizError::Png(e.to_string()))?;
    w.write_image_data(rgb).map_err(|e| VizError::Png(e.to_string()))?;
    w.finish().map_err(|e| VizError::Png(e.to_string()))?;
    Ok(out)
}

/// Encodes an opaque pixmap as an RGB PNG.
pub(crate) fn pixmap_png(pm: &Pixmap) -> Result<Vec<u8>, VizError> {
    encode_png(pm.width(), pm.height(), &rgb_bytes(pm))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Decodes an 8-bit RGB PNG to `(width, height, bytes)`.
    pub(crate) fn decode_rgb(png_bytes: &[u8]) -> (u32, u32, Vec<u8>) {
        let dec = png::Decoder::new(std::io::Cursor::new(png_bytes));
        let mut reader = dec.read_info().expect("PNG header");
        let mut buf = vec![0; reader.output_buffer_size().expect("buffer size")];
        let info = reader.next_frame(&mut buf).expect("PNG frame");
        assert_eq!(info.color_type, png::ColorType::Rgb);
        assert_eq!(info.bit_depth, png::BitDepth::Eight);
        buf.truncate(info.buffer_size());
        (info.width, info.height, buf)
    }

    #[test]
    fn numbers_and_escapes() {
        assert_eq!(num(1.0), "1");
        assert_eq!(num(-0.001), "0");
        assert_eq!(num(2.345), "2.35");
        assert_eq!(num(f64::INFINITY), "100000");
        assert_eq!(escape("a<b & \"c\"\u{1}"), "a&lt;b &amp; &quot;c&quot; ");
    }

    #[test]
    fn text_lands_where_measured() {
        let mut pm = pixmap(60, 30, Rgb::WHITE).unwrap();
        rasterize(&mut pm, &[Prim::text(30.0, 15.0, "MM", Anchor::Middle, Rgb::BLACK)]);
        let dark: Vec<(u32, u32)> = (0..30)
            .flat_map(|y| (0..60).map(move |x| (x, y)))
            .filter(|&(x, y)| pm.pixel(x, y).unwrap().red() < 128)
            .collect();
        assert!(!dark.is_empty());
        let half = text_width("MM") / 2.0;
        assert!(
            dark.iter()
                .all(|&(x, y)| (x as f64 - 30.0).abs() <= half + 1.0
                    && (y as f64 - 15.0).abs() <= 8.0)
        );
    }

    #[test]
    fn png_round_trips() {
        let rgb: Vec<u8> = (0..4 * 3 * 3).map(|i| i as u8).collect();
        let png = encode_png(4, 3, &rgb).unwrap();
        assert_eq!(decode_rgb(&png), (4, 3, rgb));
        assert!(encode_png(0, 3, &[]).is_err());
        assert!(encode_png(4, 3, &[0; 5]).is_err());
    }
}

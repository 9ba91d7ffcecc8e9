//! Line charts: a [`Figure`] of [`Series`], each a polyline with an optional band (e.g. mean
//! plus and minus one standard error), rendered to SVG ([`Figure::to_svg`]) or to an RGB PNG
//! ([`Figure::to_png`]) of the same layout, or laid out as a grid of small multiples
//! ([`grid_to_svg`], [`grid_to_png`]).
//!
//! The chart draws a frame with outward ticks and labels on the left and bottom, a light grid
//! at the major ticks (and at 2..9 times each decade on a log x axis), translucent bands under
//! the lines, a bold title, axis labels, and a legend in whichever inside corner of the plot
//! area hides the least data.
//!
//! Ranges: `y_range` / `x_range` fix an axis; otherwise it spans the data (bands included),
//! the y axis rounded out to whole tick steps. A range that is not finite, empty or (on a log
//! axis) not positive is ignored, and a reversed one is swapped.
//!
//! Data rules: a point whose x or y is not finite (or x <= 0 on a log axis) is skipped and
//! breaks its line (and its band) in two; `band[i]` is the `(lo, hi)` at `points[i].0`, and a
//! band shorter than its points covers only its own length. Lines and bands are clipped to the
//! plot area. An empty series draws nothing but still shows in the legend.
//!
//! In SVG, each series is one `<path class="series">` (breaks are extra `M` commands of the
//! same path; it is there, empty, for a series with nothing to draw), each band one
//! `<path class="band">`, a point alone between breaks a `<circle>`, and the legend `<text>`.

use super::canvas::{self, Anchor, GLYPH_H, GLYPH_W, Line, Prim, text_width};
use super::{Rgb, VizError, check_size};

/// One line of a chart.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// Legend entry; an empty name is left out of the legend.
    pub name: String,
    pub color: Rgb,
    /// `(x, y)` in drawing order.
    pub points: Vec<(f64, f64)>,
    /// `(lo, hi)` per point, drawn as a translucent band.
    pub band: Option<Vec<(f64, f64)>>,
}

impl Series {
    pub fn new(name: impl Into<String>, color: Rgb, points: Vec<(f64, f64)>) -> Series {
        Series { name: name.into(), color, points, band: None }
    }

    /// This series with a band.
    pub fn with_band(mut self, band: Vec<(f64, f64)>) -> Series {
        self.band = Some(band);
        self
    }

    /// The mean over `trials` at each `xs[i]` with a band of plus and minus one standard error
    /// (sample standard deviation over the square root of the count). `trials[t][i]` is trial
    /// `t`'s value at `xs[i]`; non-finite values and missing entries are left out of that
    /// point, and a point with no value is NaN (a break in the line). A point with one value
    /// has a zero-width band.
    pub fn from_trials(
        name: impl Into<String>,
        color: Rgb,
        xs: &[f64],
        trials: &[Vec<f64>],
    ) -> Series {
        let mut points = Vec::with_capacity(xs.len());
        let mut band = Vec::with_capacity(xs.len());
        for (i, &x) in xs.iter().enumerate() {
            let vals: Vec<f64> =
                trials.iter().filter_map(|t| t.get(i).copied()).filter(|v| v.is_finite()).collect();
            let n = vals.len() as f64;
            if vals.is_empty() {
                points.push((x, f64::NAN));
                band.push((f64::NAN, f64::NAN));
                continue;
            }
            let mean = vals.iter().sum::<f64>() / n;
            let se = if vals.len() > 1 {
                (vals.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1.0)).sqrt()
                    / n.sqrt()
            } else {
                0.0
            };
            points.push((x, mean));
            band.push((mean - se, mean + se));
        }
        Series { name: name.into(), color, points, band: Some(band) }
    }
}

/// A line chart.
#[derive(Clone, Debug, PartialEq)]
pub struct Figure {
    /// Drawn bold above the plot area; empty for none.
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    /// Logarithmic x axis (base 10); points with x <= 0 are skipped.
    pub x_log: bool,
    pub series: Vec<Series>,
    /// Fixed y axis `(lo, hi)`, e.g. `(0.0, 1.0)` for a normalised P_F.
    pub y_range: Option<(f64, f64)>,
    /// Fixed x axis `(lo, hi)`, e.g. to share one axis across small multiples.
    pub x_range: Option<(f64, f64)>,
    /// Draw the legend (when some series has a name).
    pub legend: bool,
}

impl Figure {
    /// An empty figure: linear axes, automatic ranges, legend on.
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Figure {
        Figure {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            x_log: false,
            series: Vec::new(),
            y_range: None,
            x_range: None,
            legend: true,
        }
    }

    /// The chart as a standalone SVG document of `width x height` pixels.
    pub fn to_svg(&self, width: u32, height: u32) -> Result<String, VizError> {
        check_size(width, height)?;
        let prims = layout(self, (0.0, 0.0, width as f64, height as f64), self.legend)?;
        Ok(canvas::to_svg(width, height, Rgb::WHITE, &prims))
    }

    /// The chart as an RGB PNG of `width x height` pixels.
    pub fn to_png(&self, width: u32, height: u32) -> Result<Vec<u8>, VizError> {
        let prims = layout(self, (0.0, 0.0, width as f64, height as f64), self.legend)?;
        let mut pm = canvas::pixmap(width, height, Rgb::WHITE)?;
        canvas::rasterize(&mut pm, &prims);
        canvas::pixmap_png(&pm)
    }
}

/// How [`grid_to_svg`] and [`grid_to_png`] arrange small multiples.
#[derive(Clone, Debug, PartialEq)]
pub struct GridLayout {
    /// Figures per row (at least 1); rows follow from the figure count.
    pub cols: usize,
    /// Size of each figure's cell in pixels.
    pub cell_width: u32,
    pub cell_height: u32,
    /// Bold title over the whole grid; empty for none.
    pub title: String,
    /// One legend row under the title (series names and colours in first-seen order) instead
    /// of a legend in every cell.
    pub shared_legend: bool,
}

impl Default for GridLayout {
    fn default() -> Self {
        GridLayout {
            cols: 3,
            cell_width: 320,
            cell_height: 240,
            title: String::new(),
            shared_legend: true,
        }
    }
}

/// Several figures in a grid as one SVG document.
pub fn grid_to_svg(figures: &[Figure], layout: &GridLayout) -> Result<String, VizError> {
    let (w, h, prims) = grid_prims(figures, layout)?;
    Ok(canvas::to_svg(w, h, Rgb::WHITE, &prims))
}

/// Several figures in a grid as one RGB PNG.
pub fn grid_to_png(figures: &[Figure], layout: &GridLayout) -> Result<Vec<u8>, VizError> {
    let (w, h, prims) = grid_prims(figures, layout)?;
    let mut pm = canvas::pixmap(w, h, Rgb::WHITE)?;
    canvas::rasterize(&mut pm, &prims);
    canvas::pixmap_png(&pm)
}

const TICK: f64 = 4.0;
const PAD: f64 = 6.0;
const LEGEND_ROW: f64 = 18.0;
const SWATCH: f64 = 22.0;
const AXIS: Rgb = Rgb(68, 68, 68);
const GRID: Rgb = Rgb(225, 225, 225);
const GRID_MINOR: Rgb = Rgb(242, 242, 242);
const TEXT: Rgb = Rgb(30, 30, 30);

fn grid_prims(figures: &[Figure], g: &GridLayout) -> Result<(u32, u32, Vec<Prim>), VizError> {
    if figures.is_empty() {
        return Err(VizError::Input("no figures to lay out".into()));
    }
    if g.cols == 0 {
        return Err(VizError::Input("a grid needs at least one column".into()));
    }
    check_size(g.cell_width, g.cell_height)?;
    let cols = g.cols.min(figures.len());
    let rows = figures.len().div_ceil(cols);
    let width = g.cell_width as u64 * cols as u64;
    let mut entries: Vec<(&str, Rgb)> = Vec::new();
    if g.shared_legend {
        for s in figures.iter().flat_map(|f| &f.series) {
            if !s.name.is_empty() && !entries.iter().any(|(n, _)| *n == s.name) {
                entries.push((&s.name, s.color));
            }
        }
    }
    let mut top = 0.0;
    let mut prims = Vec::new();
    if !g.title.is_empty() {
        prims.push(Prim::Text {
            x: width as f64 / 2.0,
            y: PAD + GLYPH_H / 2.0,
            text: g.title.clone(),
            anchor: Anchor::Middle,
            bold: true,
            color: TEXT,
            up: false,
        });
        top += GLYPH_H + PAD;
    }
    if !entries.is_empty() {
        // Entries centred in one row, wrapped onto more rows when they do not fit.
        let entry_w = |n: &str| SWATCH + 6.0 + text_width(n) + 18.0;
        let mut lines: Vec<Vec<(&str, Rgb)>> = vec![Vec::new()];
        let mut used = 0.0;
        for &(n, c) in &entries {
            let ew = entry_w(n);
            if used + ew > width as f64 - 2.0 * PAD && !lines.last().is_some_and(|l| l.is_empty()) {
                lines.push(Vec::new());
                used = 0.0;
            }
            used += ew;
            if let Some(l) = lines.last_mut() {
                l.push((n, c));
            }
        }
        top += PAD / 2.0;
        for line in &lines {
            let total: f64 = line.iter().map(|(n, _)| entry_w(n)).sum::<f64>() - 18.0;
            let mut x = (width as f64 - total) / 2.0;
            let y = top + LEGEND_ROW / 2.0;
            for &(n, c) in line {
                prims.push(Prim::segment((x, y), (x + SWATCH, y), c, 2.5));
                prims.push(Prim::text(x + SWATCH + 6.0, y, n, Anchor::Start, TEXT));
                x += entry_w(n);
            }
            top += LEGEND_ROW;
        }
        top += PAD / 2.0;
    }
    let top = top.ceil();
    let height = top as u64 + g.cell_height as u64 * rows as u64;
    if width > u32::MAX as u64 || height > u32::MAX as u64 {
        return Err(VizError::ImageSize { width: u32::MAX, height: u32::MAX, why: "too large" });
    }
    let (width, height) = (width as u32, height as u32);
    check_size(width, height)?;
    for (i, f) in figures.iter().enumerate() {
        let (r, c) = (i / cols, i % cols);
        let cell = (
            c as f64 * g.cell_width as f64,
            top + r as f64 * g.cell_height as f64,
            g.cell_width as f64,
            g.cell_height as f64,
        );
        prims.extend(layout(f, cell, f.legend && !g.shared_legend)?);
    }
    Ok((width, height, prims))
}

/// A finite, positive-width range from `given` or else `auto`.
fn pick_range(given: Option<(f64, f64)>, log: bool) -> Option<(f64, f64)> {
    let (a, b) = given?;
    let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
    (lo.is_finite() && hi.is_finite() && lo < hi && (!log || lo > 0.0)).then_some((lo, hi))
}

/// Widens a degenerate `(lo, hi)` (lo == hi) to something drawable.
fn widen(lo: f64, hi: f64, log: bool) -> (f64, f64) {
    if lo < hi {
        (lo, hi)
    } else if log {
        (lo / 10f64.sqrt(), lo * 10f64.sqrt())
    } else {
        let d = if lo == 0.0 { 0.5 } else { lo.abs() * 0.1 };
        (lo - d, lo + d)
    }
}

/// 1, 2, 2.5 or 5 times a power of ten, at least `raw`.
fn nice_step(raw: f64) -> f64 {
    if raw.is_nan() || raw <= 0.0 || !raw.is_finite() {
        return 1.0;
    }
    let p = 10f64.powf(raw.log10().floor());
    let m = raw / p;
    let f = if m <= 1.0 + 1e-9 {
        1.0
    } else if m <= 2.0 + 1e-9 {
        2.0
    } else if m <= 2.5 + 1e-9 {
        2.5
    } else if m <= 5.0 + 1e-9 {
        5.0
    } else {
        10.0
    };
    f * p
}

/// The 1, 2, 2.5 or 5 times a power of ten nearest to `raw` (by ratio).
fn nearest_nice(raw: f64) -> f64 {
    if raw.is_nan() || raw <= 0.0 || !raw.is_finite() {
        return 1.0;
    }
    let p = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * p)
        .min_by(|a, b| (a / raw).ln().abs().total_cmp(&(b / raw).ln().abs()))
        .unwrap_or(p)
}

/// The next nice step above `step`.
fn next_step(step: f64) -> f64 {
    nice_step(step * 1.01)
}

fn linear_ticks(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    let (first, last) = ((lo / step - 1e-9).ceil(), (hi / step + 1e-9).floor());
    if !(first.is_finite() && last.is_finite())
        || last < first
        || last - first > 1000.0
        || first.abs() > 1e15
    {
        return Vec::new();
    }
    let (first, last) = (first as i64, last as i64);
    (first..=last).map(|k| k as f64 * step).collect()
}

/// A tick label for value `v` on a linear axis of step `step`.
fn fmt_linear(v: f64, step: f64) -> String {
    let v = if v.abs() < step * 1e-6 { 0.0 } else { v };
    let mag = v.abs().max(step);
    if !(1e-4..1e6).contains(&mag) {
        return if v == 0.0 { "0".into() } else { fmt_exp(v) };
    }
    let decimals = (-(step.log10() + 1e-9).floor()).max(0.0) as usize;
    let decimals = if (step * 10f64.powi(decimals as i32)).fract().abs() > 1e-6 {
        decimals + 1
    } else {
        decimals
    };
    let decimals = decimals.min(17);
    format!("{v:.decimals$}")
}

fn fmt_exp(v: f64) -> String {
    let e = v.abs().log10().floor() as i32;
    let m = v / 10f64.powi(e);
    let m = (m * 100.0).round() / 100.0;
    if (m - m.round()).abs() < 1e-9 {
        format!("{}e{e}", m.round() as i64)
    } else {
        format!("{m}e{e}")
    }
}

/// A tick label for `10^k` times `m` on a log axis.
fn fmt_log(v: f64) -> String {
    if (1e-4..1e6).contains(&v) {
        let decimals = (-(v.log10() + 1e-9).floor()).max(0.0) as usize;
        let s = format!("{v:.decimals$}");
        if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_string() } else { s }
    } else {
        fmt_exp(v)
    }
}

/// An axis: data range, mapping to pixels, labelled major ticks and unlabelled minor ones.
struct Axis {
    lo: f64,
    hi: f64,
    log: bool,
    /// Pixel of `lo` and of `hi`.
    p0: f64,
    p1: f64,
    major: Vec<(f64, String)>,
    minor: Vec<f64>,
}

impl Axis {
    fn map(&self, v: f64) -> f64 {
        let (a, b, v) = if self.log {
            (self.lo.log10(), self.hi.log10(), v.log10())
        } else {
            (self.lo, self.hi, v)
        };
        // Halved so that spans near f64::MAX do not overflow.
        self.p0 + (0.5 * v - 0.5 * a) / (0.5 * b - 0.5 * a) * (self.p1 - self.p0)
    }

    /// `snap`: round the range out to whole steps; `fixed`: the range was given; `spacing`: the
    /// pixels wanted between linear ticks; `min_gap(labels)`: the pixels needed between ticks
    /// for the given labels.
    #[allow(clippy::too_many_arguments)]
    fn new(
        lo: f64,
        hi: f64,
        log: bool,
        (p0, p1): (f64, f64),
        snap: bool,
        fixed: bool,
        spacing: f64,
        min_gap: &dyn Fn(&[String]) -> f64,
    ) -> Axis {
        let len = (p1 - p0).abs().max(1.0);
        let mut ax = Axis { lo, hi, log, p0, p1, major: Vec::new(), minor: Vec::new() };
        if log {
            let (d0, d1) = (lo.log10().floor() as i64, hi.log10().ceil() as i64);
            let decades: Vec<i64> =
                (d0..=d1).filter(|&k| in_range(10f64.powi(k as i32), lo, hi)).collect();
            if decades.len() >= 2 {
                // Label every decade, or every n-th when the labels would touch.
                // Plain numbers, unless some decade needs an exponent: then exponents throughout.
                let exp = decades.iter().any(|&k| !(-4..6).contains(&k));
                let label =
                    |k: i64| if exp { format!("1e{k}") } else { fmt_log(10f64.powi(k as i32)) };
                let mut every = 1usize;
                loop {
                    let labels: Vec<String> =
                        decades.iter().step_by(every).map(|&k| label(k)).collect();
                    let px_per_decade = len / (hi.log10() - lo.log10());
                    if px_per_decade * every as f64 >= min_gap(&labels) || every >= decades.len() {
                        break;
                    }
                    every += 1;
                }
                for (i, &k) in decades.iter().enumerate() {
                    let v = 10f64.powi(k as i32);
                    if i % every == 0 {
                        ax.major.push((v, label(k)));
                    } else {
                        ax.minor.push(v);
                    }
                }
                if every == 1 {
                    for k in d0 - 1..=d1 {
                        for m in 2..10 {
                            let v = m as f64 * 10f64.powi(k as i32);
                            if in_range(v, lo, hi) {
                                ax.minor.push(v);
                            }
                        }
                    }
                }
            } else {
                // Less than a decade: 1-2-5 ticks as on a linear axis, placed logarithmically.
                for k in d0 - 1..=d1 {
                    for m in [1.0, 2.0, 5.0] {
                        let v = m * 10f64.powi(k as i32);
                        if in_range(v, lo, hi) {
                            ax.major.push((v, fmt_log(v)));
                        }
                    }
                }
            }
            return ax;
        }
        let target = (len / spacing).clamp(2.0, 10.0);
        let mut step = nearest_nice((hi - lo) / target);
        // On a fixed range, 2.5 steps that miss the ends give ragged ticks: use 2 instead.
        let m = step / 10f64.powf(step.log10().floor());
        let k = (hi - lo) / step;
        if fixed && (m - 2.5).abs() < 1e-9 && (k - k.round()).abs() > 1e-6 {
            step *= 0.8;
        }
        loop {
            let (l, h) = if snap {
                ((lo / step).floor() * step, (hi / step).ceil() * step)
            } else {
                (lo, hi)
            };
            let ticks = linear_ticks(l, h, step);
            let labels: Vec<String> = ticks.iter().map(|&v| fmt_linear(v, step)).collect();
            let gap = len * step / (h - l);
            if gap >= min_gap(&labels) || ticks.len() <= 2 {
                ax.lo = l;
                ax.hi = h;
                ax.major = ticks.into_iter().zip(labels).collect();
                return ax;
            }
            step = next_step(step);
        }
    }
}

fn in_range(v: f64, lo: f64, hi: f64) -> bool {
    let eps = (hi - lo).abs() * 1e-9;
    v >= lo - eps && v <= hi + eps
}

/// Valid `(x, y)` runs of a series, split at skipped points.
fn runs(points: &[(f64, f64)], log: bool) -> Vec<Vec<(f64, f64)>> {
    split_valid(
        points.iter().map(|&(x, y)| ((x, y), x.is_finite() && y.is_finite() && (!log || x > 0.0))),
    )
}

fn split_valid<T: Copy>(items: impl Iterator<Item = (T, bool)>) -> Vec<Vec<T>> {
    let mut out: Vec<Vec<T>> = vec![Vec::new()];
    for (it, ok) in items {
        if ok {
            if let Some(r) = out.last_mut() {
                r.push(it);
            }
        } else if !out.last().is_some_and(|r| r.is_empty()) {
            out.push(Vec::new());
        }
    }
    out.retain(|r| !r.is_empty());
    out
}

/// Valid `(x, lo, hi)` runs of a band.
fn band_runs(s: &Series, log: bool) -> Vec<Vec<(f64, f64, f64)>> {
    let Some(band) = &s.band else { return Vec::new() };
    split_valid(s.points.iter().zip(band).map(|(&(x, _), &(a, b))| {
        let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
        ((x, lo, hi), x.is_finite() && lo.is_finite() && hi.is_finite() && (!log || x > 0.0))
    }))
}

/// `pts` without the points that lie within a quarter pixel of the last one kept (the last
/// point always stays), which keeps dense series small in SVG and changes no pixel.
fn thin(pts: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    if pts.len() <= 2 {
        return pts;
    }
    let last = pts[pts.len() - 1];
    let mut out: Vec<(f64, f64)> = Vec::with_capacity(pts.len());
    for &p in &pts[..pts.len() - 1] {
        if out.last().is_none_or(|q| (p.0 - q.0).abs() > 0.25 || (p.1 - q.1).abs() > 0.25) {
            out.push(p);
        }
    }
    out.push(last);
    out
}

/// The primitives of `fig` drawn into the cell `(x, y, w, h)`.
fn layout(fig: &Figure, cell: (f64, f64, f64, f64), legend: bool) -> Result<Vec<Prim>, VizError> {
    let (cx, cy, cw, ch) = cell;
    let too_small = || VizError::ImageSize {
        width: cw as u32,
        height: ch as u32,
        why: "too small for the plot",
    };
    let log = fig.x_log;
    let lines: Vec<Vec<Vec<(f64, f64)>>> =
        fig.series.iter().map(|s| runs(&s.points, log)).collect();
    let bands: Vec<Vec<Vec<(f64, f64, f64)>>> =
        fig.series.iter().map(|s| band_runs(s, log)).collect();

    // Data ranges.
    let mut xs = (f64::INFINITY, f64::NEG_INFINITY);
    let mut ys = (f64::INFINITY, f64::NEG_INFINITY);
    let grow = |r: &mut (f64, f64), v: f64| {
        r.0 = r.0.min(v);
        r.1 = r.1.max(v);
    };
    for &(x, y) in lines.iter().flatten().flatten() {
        grow(&mut xs, x);
        grow(&mut ys, y);
    }
    for &(x, lo, hi) in bands.iter().flatten().flatten() {
        grow(&mut xs, x);
        grow(&mut ys, lo);
        grow(&mut ys, hi);
    }
    let x_fixed = pick_range(fig.x_range, log);
    let y_fixed = pick_range(fig.y_range, false);
    let (x_lo, x_hi) = x_fixed.unwrap_or_else(|| {
        if xs.0 <= xs.1 {
            widen(xs.0, xs.1, log)
        } else if log {
            (1.0, 10.0)
        } else {
            (0.0, 1.0)
        }
    });
    let (y_lo, y_hi) =
        y_fixed.unwrap_or_else(|| if ys.0 <= ys.1 { widen(ys.0, ys.1, false) } else { (0.0, 1.0) });

    // Margins. The y ticks are chosen first (they depend only on the height), then the left
    // margin is made wide enough for their labels.
    let top = cy + PAD + if fig.title.is_empty() { 0.0 } else { GLYPH_H + PAD };
    let bottom = cy + ch
        - PAD
        - GLYPH_H
        - TICK
        - 2.0
        - if fig.x_label.is_empty() { 0.0 } else { GLYPH_H + 2.0 };
    if bottom - top < 20.0 {
        return Err(too_small());
    }
    let y_gap = |_: &[String]| GLYPH_H + 10.0;
    let yaxis = Axis::new(
        y_lo,
        y_hi,
        false,
        (bottom, top),
        y_fixed.is_none(),
        y_fixed.is_some(),
        50.0,
        &y_gap,
    );
    let label_w = yaxis.major.iter().map(|(_, l)| text_width(l)).fold(0.0, f64::max);
    let left =
        cx + PAD + if fig.y_label.is_empty() { 0.0 } else { GLYPH_H + PAD } + label_w + TICK + 3.0;
    let x_gap = |labels: &[String]| {
        labels.iter().map(|l| text_width(l)).fold(0.0, f64::max) + 2.0 * GLYPH_W
    };
    // Leave room right of the plot for half the widest x label, which may sit on the edge.
    let right_room = |labels: &[String]| labels.last().map_or(0.0, |l| text_width(l) / 2.0);
    let mut right = cx + cw - PAD.max(12.0);
    let mut xaxis =
        Axis::new(x_lo, x_hi, log, (left, right), false, x_fixed.is_some(), 100.0, &x_gap);
    let last_labels: Vec<String> = xaxis.major.iter().map(|(_, l)| l.clone()).collect();
    let room = right_room(&last_labels);
    if room + 2.0 > cx + cw - right {
        right = cx + cw - room - 2.0;
        xaxis = Axis::new(x_lo, x_hi, log, (left, right), false, x_fixed.is_some(), 100.0, &x_gap);
    }
    if right - left < 20.0 {
        return Err(too_small());
    }
    // Crisp 1-pixel lines sit on half pixels.
    let (l, r, t, b) =
        (left.round() + 0.5, right.round() + 0.5, top.round() + 0.5, bottom.round() + 0.5);
    xaxis.p0 = l;
    xaxis.p1 = r;
    let mut yaxis = yaxis;
    yaxis.p0 = b;
    yaxis.p1 = t;
    let clip = Some((l, t, r - l, b - t));

    let mut prims = Vec::new();
    // Grid.
    let vline = |x: f64, c: Rgb| Prim::segment((x.round() + 0.5, t), (x.round() + 0.5, b), c, 1.0);
    let hline = |y: f64, c: Rgb| Prim::segment((l, y.round() + 0.5), (r, y.round() + 0.5), c, 1.0);
    for &v in &xaxis.minor {
        prims.push(vline(xaxis.map(v), GRID_MINOR));
    }
    for (v, _) in &xaxis.major {
        prims.push(vline(xaxis.map(*v), GRID));
    }
    for (v, _) in &yaxis.major {
        prims.push(hline(yaxis.map(*v), GRID));
    }
    // Bands, then lines.
    let to_px = |x: f64, y: f64| (xaxis.map(x), yaxis.map(y));
    for (s, runs) in fig.series.iter().zip(&bands) {
        let polygons: Vec<Vec<(f64, f64)>> = runs
            .iter()
            .map(|run| {
                let mut poly = thin(run.iter().map(|&(x, _, hi)| to_px(x, hi)).collect());
                poly.extend(thin(run.iter().rev().map(|&(x, lo, _)| to_px(x, lo)).collect()));
                poly
            })
            .collect();
        prims.push(Prim::Fill { polygons, color: s.color, opacity: 0.2, clip, class: "band" });
    }
    let px_lines: Vec<Vec<Vec<(f64, f64)>>> = lines
        .iter()
        .map(|runs| {
            runs.iter().map(|run| thin(run.iter().map(|&(x, y)| to_px(x, y)).collect())).collect()
        })
        .collect();
    for (s, subpaths) in fig.series.iter().zip(&px_lines) {
        // A lone point (between breaks) shows as a dot when it is inside the plot area.
        for sp in subpaths.iter().filter(|sp| sp.len() == 1) {
            let (x, y) = sp[0];
            if x >= l - 0.5 && x <= r + 0.5 && y >= t - 0.5 && y <= b + 0.5 {
                prims.push(Prim::Circle {
                    cx: x,
                    cy: y,
                    r: 2.5,
                    fill: Some((s.color, 1.0)),
                    stroke: None,
                });
            }
        }
        prims.push(Prim::Line(Line {
            subpaths: subpaths.iter().filter(|sp| sp.len() >= 2).cloned().collect(),
            color: s.color,
            width: 2.0,
            opacity: 1.0,
            dash: None,
            clip,
            class: "series",
        }));
    }
    // Frame, ticks, labels.
    prims.push(Prim::Rect {
        x: l,
        y: t,
        w: r - l,
        h: b - t,
        fill: None,
        stroke: Some((AXIS, 1.0)),
    });
    for (v, label) in &xaxis.major {
        let x = xaxis.map(*v).round() + 0.5;
        prims.push(Prim::segment((x, b), (x, b + TICK), AXIS, 1.0));
        prims.push(Prim::text(
            x,
            b + TICK + 2.0 + GLYPH_H / 2.0,
            label.clone(),
            Anchor::Middle,
            TEXT,
        ));
    }
    for &v in &xaxis.minor {
        let x = xaxis.map(v).round() + 0.5;
        prims.push(Prim::segment((x, b), (x, b + TICK / 2.0), AXIS, 1.0));
    }
    for (v, label) in &yaxis.major {
        let y = yaxis.map(*v).round() + 0.5;
        prims.push(Prim::segment((l - TICK, y), (l, y), AXIS, 1.0));
        prims.push(Prim::text(l - TICK - 3.0, y, label.clone(), Anchor::End, TEXT));
    }
    if !fig.title.is_empty() {
        prims.push(Prim::Text {
            x: (l + r) / 2.0,
            y: cy + PAD + GLYPH_H / 2.0,
            text: fig.title.clone(),
            anchor: Anchor::Middle,
            bold: true,
            color: TEXT,
            up: false,
        });
    }
    if !fig.x_label.is_empty() {
        let y = b + TICK + 2.0 + GLYPH_H + 2.0 + GLYPH_H / 2.0;
        prims.push(Prim::text((l + r) / 2.0, y, fig.x_label.clone(), Anchor::Middle, TEXT));
    }
    if !fig.y_label.is_empty() {
        prims.push(Prim::Text {
            x: cx + PAD + GLYPH_H / 2.0,
            y: (t + b) / 2.0,
            text: fig.y_label.clone(),
            anchor: Anchor::Middle,
            bold: false,
            color: TEXT,
            up: true,
        });
    }
    if legend {
        prims.extend(legend_prims(fig, &px_lines, (l, t, r, b)));
    }
    Ok(prims)
}

/// The legend box in the inside corner of the plot area `(l, t, r, b)` that covers the fewest
/// line samples; nothing when no series is named or the box does not fit.
fn legend_prims(
    fig: &Figure,
    px_lines: &[Vec<Vec<(f64, f64)>>],
    (l, t, r, b): (f64, f64, f64, f64),
) -> Vec<Prim> {
    let named: Vec<&Series> = fig.series.iter().filter(|s| !s.name.is_empty()).collect();
    if named.is_empty() {
        return Vec::new();
    }
    let text_w = named.iter().map(|s| text_width(&s.name)).fold(0.0, f64::max);
    let (w, h) = (
        (SWATCH + 6.0 + text_w + 2.0 * PAD).round(),
        (named.len() as f64 * LEGEND_ROW + PAD).round(),
    );
    let inset = 8.0;
    if w + 2.0 * inset > r - l || h + 2.0 * inset > b - t {
        return Vec::new();
    }
    // Matplotlib's "best" order: upper right, upper left, lower left, lower right.
    let corners = [
        (r - inset - w, t + inset),
        (l + inset, t + inset),
        (l + inset, b - inset - h),
        (r - inset - w, b - inset - h),
    ];
    let cost = |(x0, y0): (f64, f64)| {
        let inside = |(x, y): (f64, f64)| {
            x >= x0 - 2.0 && x <= x0 + w + 2.0 && y >= y0 - 2.0 && y <= y0 + h + 2.0
        };
        let mut n = 0usize;
        for sp in px_lines.iter().flatten() {
            for seg in sp.windows(2) {
                let (a, c) = (seg[0], seg[1]);
                let steps = (((c.0 - a.0).hypot(c.1 - a.1) / 3.0).ceil() as usize).clamp(1, 10_000);
                n += (0..steps)
                    .filter(|&k| {
                        let f = k as f64 / steps as f64;
                        inside((a.0 + f * (c.0 - a.0), a.1 + f * (c.1 - a.1)))
                    })
                    .count();
            }
            if sp.len() == 1 && inside(sp[0]) {
                n += 1;
            }
        }
        n
    };
    let (x0, y0) = corners.iter().copied().min_by_key(|&c| cost(c)).unwrap_or(corners[0]);
    let (x0, y0) = (x0.round() + 0.5, y0.round() + 0.5);
    let mut prims = vec![
        Prim::Fill {
            polygons: vec![vec![(x0, y0), (x0 + w, y0), (x0 + w, y0 + h), (x0, y0 + h)]],
            color: Rgb::WHITE,
            opacity: 0.9,
            clip: None,
            class: "legend",
        },
        Prim::Rect { x: x0, y: y0, w, h, fill: None, stroke: Some((Rgb(200, 200, 200), 1.0)) },
    ];
    for (i, s) in named.iter().enumerate() {
        let y = y0 + PAD / 2.0 + (i as f64 + 0.5) * LEGEND_ROW;
        let x = x0 + PAD;
        if s.band.is_some() {
            prims.push(Prim::Rect {
                x,
                y: y - 5.0,
                w: SWATCH,
                h: 10.0,
                fill: Some(s.color.lerp(Rgb::WHITE, 0.8)),
                stroke: None,
            });
        }
        prims.push(Prim::segment((x, y), (x + SWATCH, y), s.color, 2.0));
        prims.push(Prim::text(x + SWATCH + 6.0, y, s.name.clone(), Anchor::Start, TEXT));
    }
    prims
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::viz::canvas::tests::decode_rgb;

    fn fig5() -> Figure {
        let xs: Vec<f64> = (1..=2000).map(|i| i as f64).collect();
        let curve = |rate: f64| -> Series {
            let pts: Vec<(f64, f64)> =
                xs.iter().map(|&x| (x, 1.0 - (-(x / rate)).exp() * 0.6)).collect();
            let band = pts.iter().map(|&(_, y)| (y - 0.03, y + 0.03)).collect();
            Series::new("", Rgb::BLUE, pts).with_band(band)
        };
        let mut f = Figure::new("Normalised P_F", "iteration", "P_F / best");
        f.x_log = true;
        f.y_range = Some((0.0, 1.0));
        for (name, color, rate) in [
            ("uniform", Rgb::BLUE, 800.0),
            ("thompson", Rgb::ORANGE, 200.0),
            ("dexnet", Rgb::GREEN, 50.0),
        ] {
            let mut s = curve(rate);
            s.name = name.into();
            s.color = color;
            f.series.push(s);
        }
        f
    }

    #[test]
    fn svg_parses_with_one_path_per_series_and_the_legend() {
        for log in [true, false] {
            let mut f = fig5();
            f.x_log = log;
            let svg = f.to_svg(640, 420).unwrap();
            let doc = roxmltree::Document::parse(&svg).expect("well-formed SVG");
            let root = doc.root_element();
            assert_eq!(root.tag_name().name(), "svg");
            assert_eq!(root.attribute("width"), Some("640"));
            let series: Vec<_> =
                doc.descendants().filter(|n| n.attribute("class") == Some("series")).collect();
            assert_eq!(series.len(), 3);
            assert_eq!(series[2].attribute("stroke"), Some(Rgb::GREEN.hex().as_str()));
            assert_eq!(
                doc.descendants().filter(|n| n.attribute("class") == Some("band")).count(),
                3
            );
            let texts: Vec<&str> = doc
                .descendants()
                .filter(|n| n.has_tag_name("text"))
                .filter_map(|n| n.text())
                .collect();
            for name in
                ["uniform", "thompson", "dexnet", "Normalised P_F", "iteration", "P_F / best"]
            {
                assert!(texts.contains(&name), "missing text {name} in {texts:?}");
            }
            if log {
                for tick in ["1", "10", "100", "1000"] {
                    assert!(texts.contains(&tick), "missing tick {tick}");
                }
            } else {
                for tick in ["500", "1000", "1500", "2000"] {
                    assert!(texts.contains(&tick), "missing tick {tick} in {texts:?}");
                }
            }
            for tick in ["0.0", "0.2", "1.0"] {
                assert!(texts.contains(&tick), "missing y tick {tick} in {texts:?}");
            }
        }
    }

    #[test]
    fn png_has_the_requested_size_and_shows_the_lines() {
        let f = fig5();
        let (w, h, rgb) = decode_rgb(&f.to_png(500, 300).unwrap());
        assert_eq!((w, h), (500, 300));
        assert_eq!(rgb.len(), 500 * 300 * 3);
        let px = |x: usize, y: usize| &rgb[(y * 500 + x) * 3..(y * 500 + x) * 3 + 3];
        assert_eq!(px(0, 0), &[255, 255, 255]);
        let green = (0..500 * 300).filter(|&i| {
            let p = px(i % 500, i / 500);
            p[1] > 120 && p[0] < 100 && p[2] < 100
        });
        assert!(green.count() > 200, "the dexnet line is drawn");
        // Some dark text pixels (tick labels) exist.
        assert!((0..500 * 300).any(|i| px(i % 500, i / 500)[0] < 60));
    }

    #[test]
    fn bad_input_is_skipped_or_refused() {
        let mut f = Figure::new("", "", "");
        assert!(f.to_svg(200, 150).is_ok(), "an empty figure draws empty axes");
        f.series.push(Series::new("empty", Rgb::RED, Vec::new()));
        f.series.push(
            Series::new(
                "nan",
                Rgb::BLUE,
                vec![(1.0, f64::NAN), (2.0, 1.0), (f64::INFINITY, 2.0), (3.0, 2.0), (4.0, 3.0)],
            )
            .with_band(vec![(0.0, 1.0)]),
        );
        f.series.push(Series::new("one", Rgb::GREEN, vec![(f64::NAN, f64::NAN), (2.5, 1.5)]));
        f.x_log = true;
        f.y_range = Some((f64::NAN, 1.0));
        f.x_range = Some((-1.0, 10.0));
        let svg = f.to_svg(300, 200).unwrap();
        let doc = roxmltree::Document::parse(&svg).unwrap();
        assert_eq!(doc.descendants().filter(|n| n.attribute("class") == Some("series")).count(), 3);
        // The NaN breaks the line into runs: (2,1) alone, a dot, and (3,2)-(4,3), a line.
        let blue = Rgb::BLUE.hex();
        let d = doc.descendants().find(|n| n.attribute("stroke") == Some(blue.as_str())).unwrap();
        assert_eq!(d.attribute("d").unwrap().matches('M').count(), 1);
        assert_eq!(
            doc.descendants()
                .filter(|n| n.has_tag_name("circle") && n.attribute("fill") == Some(blue.as_str()))
                .count(),
            1
        );
        assert!(f.to_png(300, 200).is_ok());
        for (w, h) in [(0, 100), (100, 0), (40, 30), (100_000, 10)] {
            assert!(matches!(f.to_png(w, h), Err(VizError::ImageSize { .. })), "{w}x{h}");
            assert!(f.to_svg(w, h).is_err(), "{w}x{h}");
        }
        // Huge values stay finite in the output.
        f.series.push(Series::new(
            "huge",
            Rgb::PURPLE,
            vec![(1.0, 1e300), (2.0, -1e300), (1e300, 0.0)],
        ));
        f.y_range = Some((0.0, 1.0));
        let svg = f.to_svg(300, 200).unwrap();
        assert!(!svg.contains("NaN") && !svg.contains("inf"));
        assert!(f.to_png(300, 200).is_ok());
        // Extreme automatic ranges: overflowing spans, tiny spans, hundreds of decades.
        for (log, pts) in [
            (false, vec![(-1e308, -1e308), (1e308, 1e308)]),
            (false, vec![(1.0, 1.0), (1.0 + 1e-15, 1.0 + 1e-15)]),
            (true, vec![(1e-300, 1e-300), (1e300, 1e300)]),
            (true, vec![(5.0, 0.0), (5.0, 0.0)]),
        ] {
            let mut g = Figure::new("t", "x", "y");
            g.x_log = log;
            g.series.push(Series::new("s", Rgb::RED, pts));
            let svg = g.to_svg(320, 240).unwrap();
            roxmltree::Document::parse(&svg).unwrap();
            assert!(!svg.contains("NaN") && !svg.contains("inf"), "{svg}");
            assert!(g.to_png(320, 240).is_ok());
        }
    }

    #[test]
    fn trials_give_mean_and_standard_error() {
        let s = Series::from_trials(
            "t",
            Rgb::BLUE,
            &[1.0, 2.0, 3.0],
            &[vec![1.0, 2.0, f64::NAN], vec![3.0, 2.0]],
        );
        assert_eq!(s.points[0], (1.0, 2.0));
        let (lo, hi) = s.band.as_ref().unwrap()[0];
        // Values 1 and 3: sample sd sqrt(2), standard error sqrt(2) / sqrt(2) = 1.
        assert!((lo - 1.0).abs() < 1e-12 && (hi - 3.0).abs() < 1e-12, "{lo} {hi}");
        assert_eq!(s.band.as_ref().unwrap()[1], (2.0, 2.0));
        assert!(s.points[2].1.is_nan());
    }

    #[test]
    fn ticks_are_nice() {
        assert_eq!(nice_step(0.13), 0.2);
        assert_eq!(nice_step(420.0), 500.0);
        assert_eq!(nearest_nice(523.0), 500.0);
        assert_eq!(nearest_nice(0.13), 0.1);
        let pts = vec![(0.0, 0.0), (0.1, 0.1), (0.2, 0.0), (1.0, 0.0), (1.1, 0.0)];
        assert_eq!(thin(pts), vec![(0.0, 0.0), (1.0, 0.0), (1.1, 0.0)]);
        assert_eq!(fmt_linear(0.30000000000000004, 0.1), "0.3");
        assert_eq!(fmt_linear(2.5, 2.5), "2.5");
        assert_eq!(fmt_linear(1500.0, 500.0), "1500");
        assert_eq!(fmt_log(0.01), "0.01");
        assert_eq!(fmt_log(1e7), "1e7");
        let gap = |_: &[String]| 30.0;
        let ax = Axis::new(0.03, 0.97, false, (0.0, 300.0), true, false, 60.0, &gap);
        assert_eq!((ax.lo, ax.hi), (0.0, 1.0));
    }

    #[test]
    fn grid_lays_out_small_multiples() {
        let figs: Vec<Figure> = (0..5)
            .map(|i| {
                let mut f = fig5();
                f.title = format!("object {i}");
                f
            })
            .collect();
        let g = GridLayout {
            cols: 3,
            cell_width: 300,
            cell_height: 220,
            title: "Per object".into(),
            shared_legend: true,
        };
        let svg = grid_to_svg(&figs, &g).unwrap();
        let doc = roxmltree::Document::parse(&svg).unwrap();
        assert_eq!(
            doc.descendants().filter(|n| n.attribute("class") == Some("series")).count(),
            15
        );
        let texts: Vec<&str> =
            doc.descendants().filter(|n| n.has_tag_name("text")).filter_map(|n| n.text()).collect();
        assert_eq!(texts.iter().filter(|t| **t == "dexnet").count(), 1, "one shared legend");
        let (w, h, _) = decode_rgb(&grid_to_png(&figs, &g).unwrap());
        assert_eq!(w, 900);
        assert!(h > 440 && h < 500, "{h}");
        assert!(grid_to_svg(&[], &g).is_err());
        assert!(grid_to_png(&figs, &GridLayout { cols: 0, ..g.clone() }).is_err());
    }
}

//! Reading a grid without copying it: trilinear values, their gradient, and ray contacts.
//!
//! The values may be a plain `[f32]` or the archived `[Archived<f32>]` of a database record
//! (rkyv with `unaligned` + `little_endian`: `rend::unaligned::f32_ule`), through
//! [`GridValues`].
//!
//! **Inside the grid box** (`origin` to `origin + h * (dim - 1)` on each axis) the value is the
//! trilinear interpolant of the eight surrounding voxel centres and the gradient is the exact
//! gradient of that interpolant (continuous inside a cell, one-sided on cell faces; it points
//! along the outward surface normal near the surface).
//! **Outside the box** the value is the interpolant at the nearest point `q` of the box plus
//! `|p - q|`, which is continuous, grows with distance and stays positive around any grid whose
//! border is positive (every grid [`super::compute`] builds with padding). Its gradient is the
//! interpolant's along the axes where `p` is inside the box and `(p - q) / |p - q|` along the
//! others.
//! **Non-finite points** (NaN or infinite coordinates) get `+inf` and a zero gradient; they
//! never panic.

use crate::math::{Point3, Real, Vector3};
/// `rkyv::Archived<f32>`: with the pinned features (`little_endian`, `unaligned`) this is
/// `rend::unaligned::f32_ule`, an alignment-1 little-endian `f32`. Named through its alias
/// because coherence cannot see through the `Archive::Archived` projection.
use rkyv::primitive::ArchivedF32;

use super::SdfError;

/// Read access to a grid's `dim^3` values, whatever their storage.
pub trait GridValues {
    /// Number of values.
    fn len(&self) -> usize;
    /// Value `i`, or `+inf` past the end (so a short buffer reads as "far outside" rather
    /// than panicking).
    fn get(&self, i: usize) -> f32;
    /// True when there are no values.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The eight values at `b`, `b + 1`, `b + sy`, `b + sy + 1`, `b + sx`, ... `b + sx + sy + 1`
    /// (a trilinear cell; `sy < sx`), `+inf` for any past the end. Implementations override it
    /// to check the bounds once.
    #[inline]
    fn cell(&self, b: usize, sy: usize, sx: usize) -> [f32; 8] {
        [
            self.get(b),
            self.get(b + 1),
            self.get(b + sy),
            self.get(b + sy + 1),
            self.get(b + sx),
            self.get(b + sx + 1),
            self.get(b + sx + sy),
            self.get(b + sx + sy + 1),
        ]
    }
}

/// One bounds check for the whole cell, then plain loads.
macro_rules! cell_from_slice {
    ($s:expr, $b:expr, $sy:expr, $sx:expr, $conv:expr) => {{
        match $s.get($b..$b + $sx + $sy + 2) {
            Some(w) => {
                let c = $conv;
                [
                    c(&w[0]),
                    c(&w[1]),
                    c(&w[$sy]),
                    c(&w[$sy + 1]),
                    c(&w[$sx]),
                    c(&w[$sx + 1]),
                    c(&w[$sx + $sy]),
                    c(&w[$sx + $sy + 1]),
                ]
            }
            None => [0, 1, $sy, $sy + 1, $sx, $sx + 1, $sx + $sy, $sx + $sy + 1]
                .map(|o| GridValues::get($s, $b + o)),
        }
    }};
}

impl GridValues for [f32] {
    #[inline]
    fn len(&self) -> usize {
        <[f32]>::len(self)
    }
    #[inline]
    fn get(&self, i: usize) -> f32 {
        match <[f32]>::get(self, i) {
            Some(v) => *v,
            None => f32::INFINITY,
        }
    }
    #[inline]
    fn cell(&self, b: usize, sy: usize, sx: usize) -> [f32; 8] {
        cell_from_slice!(self, b, sy, sx, |v: &f32| *v)
    }
}

impl GridValues for [ArchivedF32] {
    #[inline]
    fn len(&self) -> usize {
        <[ArchivedF32]>::len(self)
    }
    #[inline]
    fn get(&self, i: usize) -> f32 {
        match <[ArchivedF32]>::get(self, i) {
            Some(v) => v.to_native(),
            None => f32::INFINITY,
        }
    }
    #[inline]
    fn cell(&self, b: usize, sy: usize, sx: usize) -> [f32; 8] {
        cell_from_slice!(self, b, sy, sx, |v: &ArchivedF32| v.to_native())
    }
}

/// A borrowed grid: the frame plus a reference to the values.
#[derive(Debug)]
pub struct SdfView<'a, V: ?Sized + GridValues> {
    pub(super) dim: u32,
    pub(super) origin: [f64; 3],
    pub(super) voxel_size: f64,
    pub(super) values: &'a V,
}

impl<V: ?Sized + GridValues> Clone for SdfView<'_, V> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<V: ?Sized + GridValues> Copy for SdfView<'_, V> {}

/// Largest number of marching steps [`SdfView::find_zero_crossing`] takes.
const MAX_STEPS: usize = 1 << 16;

impl<'a, V: ?Sized + GridValues> SdfView<'a, V> {
    /// A view over `values` (`dim^3` of them, `[i][j][k]`, `k` fastest).
    pub fn new(
        dim: u32,
        origin: [f64; 3],
        voxel_size: f64,
        values: &'a V,
    ) -> Result<Self, SdfError> {
        let expected = (dim as usize).pow(3);
        if dim < 2 || values.len() != expected {
            return Err(SdfError::ValuesLength { dim, expected, found: values.len() });
        }
        if !(voxel_size > 0.0 && voxel_size.is_finite()) {
            return Err(SdfError::BadVoxelSize(voxel_size));
        }
        if !origin.iter().all(|c| c.is_finite()) {
            return Err(SdfError::BadOrigin(origin));
        }
        Ok(SdfView { dim, origin, voxel_size, values })
    }

    pub fn dim(&self) -> u32 {
        self.dim
    }
    pub fn origin(&self) -> [f64; 3] {
        self.origin
    }
    pub fn voxel_size(&self) -> f64 {
        self.voxel_size
    }
    pub fn values(&self) -> &'a V {
        self.values
    }

    /// Value of voxel `(i, j, k)` (`+inf` outside the grid).
    #[inline]
    pub fn at(&self, i: usize, j: usize, k: usize) -> f32 {
        let d = self.dim as usize;
        if i >= d || j >= d || k >= d {
            return f32::INFINITY;
        }
        self.values.get((i * d + j) * d + k)
    }

    /// The trilinear cell (its lowest corner) [`Self::value`] reads for a finite `p`, and the
    /// distance from `p` to the box (0 inside), which [`Self::value`] adds to the value at the
    /// clamped point.
    #[inline]
    pub(crate) fn cell_and_outside(&self, p: &Point3) -> ([usize; 3], Real) {
        let (base, _, off, outside) = self.locate(p);
        (base, if outside { off.norm() } else { 0.0 })
    }

    /// Grid coordinates of `p`, clamped into the box, and the clamping offset `p - q` (metres).
    #[inline(always)]
    fn locate(&self, p: &Point3) -> ([usize; 3], [Real; 3], Vector3, bool) {
        let inv = 1.0 / self.voxel_size;
        let top = (self.dim - 1) as Real;
        let mut base = [0usize; 3];
        let mut frac = [0.0; 3];
        let mut off = Vector3::zeros();
        let mut outside = false;
        for a in 0..3 {
            let g = (p[a] - self.origin[a]) * inv;
            // Plain comparisons: `p` is finite here, so `clamp`'s NaN handling is not needed.
            let gc = if g < 0.0 {
                0.0
            } else if g > top {
                top
            } else {
                g
            };
            if gc != g {
                outside = true;
                off[a] = (g - gc) * self.voxel_size;
            }
            // The last cell takes the top face, so `i0 + 1` stays in the grid.
            // `gc >= 0`, so truncation is floor (and avoids a libm call on baseline x86-64).
            let i0 = (gc as usize).min(self.dim as usize - 2);
            base[a] = i0;
            frac[a] = gc - i0 as Real;
        }
        (base, frac, off, outside)
    }

    #[inline(always)]
    fn corners(&self, base: [usize; 3]) -> [Real; 8] {
        let d = self.dim as usize;
        let b = (base[0] * d + base[1]) * d + base[2];
        self.values.cell(b, d, d * d).map(|v| v as Real)
    }

    /// Signed distance at `p` (metres, trilinear; see the module comment outside the grid).
    #[inline]
    pub fn value(&self, p: &Point3) -> Real {
        if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
            return Real::INFINITY;
        }
        let (base, [fx, fy, fz], off, outside) = self.locate(p);
        let c = self.corners(base);
        let c00 = c[0] + (c[1] - c[0]) * fz;
        let c01 = c[2] + (c[3] - c[2]) * fz;
        let c10 = c[4] + (c[5] - c[4]) * fz;
        let c11 = c[6] + (c[7] - c[6]) * fz;
        let c0 = c00 + (c01 - c00) * fy;
        let c1 = c10 + (c11 - c10) * fy;
        let v = c0 + (c1 - c0) * fx;
        let v = if outside { v + off.norm() } else { v };
        // Only a buffer shorter than dim^3 (reads of +inf) can produce NaN here.
        if v.is_nan() { Real::INFINITY } else { v }
    }

    /// Gradient of [`Self::value`] at `p` (per metre).
    #[inline]
    pub fn gradient(&self, p: &Point3) -> Vector3 {
        self.value_and_gradient(p).1
    }

    /// Value and gradient together, sharing the eight reads.
    #[inline]
    pub fn value_and_gradient(&self, p: &Point3) -> (Real, Vector3) {
        if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
            return (Real::INFINITY, Vector3::zeros());
        }
        let (base, [fx, fy, fz], off, outside) = self.locate(p);
        let c = self.corners(base);
        // Along z first: four edge values and their z slopes.
        let e00 = c[0] + (c[1] - c[0]) * fz;
        let e01 = c[2] + (c[3] - c[2]) * fz;
        let e10 = c[4] + (c[5] - c[4]) * fz;
        let e11 = c[6] + (c[7] - c[6]) * fz;
        let s00 = c[1] - c[0];
        let s01 = c[3] - c[2];
        let s10 = c[5] - c[4];
        let s11 = c[7] - c[6];
        let f0 = e00 + (e01 - e00) * fy;
        let f1 = e10 + (e11 - e10) * fy;
        let v = f0 + (f1 - f0) * fx;
        let inv = 1.0 / self.voxel_size;
        let gx = (f1 - f0) * inv;
        let gy = ((e01 - e00) + ((e11 - e10) - (e01 - e00)) * fx) * inv;
        let sz0 = s00 + (s01 - s00) * fy;
        let sz1 = s10 + (s11 - s10) * fy;
        let gz = (sz0 + (sz1 - sz0) * fx) * inv;
        if v.is_nan() {
            return (Real::INFINITY, Vector3::zeros());
        }
        let mut g = Vector3::new(gx, gy, gz);
        if outside {
            let n = off.norm();
            for a in 0..3 {
                if off[a] != 0.0 {
                    g[a] = off[a] / n;
                }
            }
            return (v + n, g);
        }
        (v, g)
    }

    /// Marches from `start` along `dir` (any length; normalised here) for at most `t_max`
    /// metres and returns the first place the value goes from positive to non-positive, i.e.
    /// where the ray enters the surface: `(t, point)` with `t` in metres from `start`. A start
    /// inside the object first marches out. The crossing is refined by the Illinois variant
    /// of regula falsi until `|value| < 1e-6` voxel. `None` when the ray never enters within
    /// `t_max`, or for a zero or non-finite direction, start or `t_max`.
    pub fn find_zero_crossing(
        &self,
        start: &Point3,
        dir: &Vector3,
        t_max: Real,
    ) -> Option<(Real, Point3)> {
        let len = dir.norm();
        let finite_start = start.coords.iter().all(|c| c.is_finite());
        if !(len > 0.0 && len.is_finite() && finite_start && t_max >= 0.0) {
            return None;
        }
        let d = dir / len;
        let h = self.voxel_size;
        // Only the grid box (plus a voxel) can hold a crossing of a positive-border grid.
        let (mut lo, mut hi) = (0.0, if t_max.is_finite() { t_max } else { Real::INFINITY });
        for a in 0..3 {
            let b0 = self.origin[a] - h;
            let b1 = self.origin[a] + h * self.dim as Real;
            if d[a] == 0.0 {
                if start[a] < b0 || start[a] > b1 {
                    return None;
                }
            } else {
                let (mut ta, mut tb) = ((b0 - start[a]) / d[a], (b1 - start[a]) / d[a]);
                if ta > tb {
                    std::mem::swap(&mut ta, &mut tb);
                }
                lo = Real::max(lo, ta);
                hi = Real::min(hi, tb);
            }
        }
        if !(lo <= hi) {
            return None;
        }
        let at = |t: Real| self.value(&(start + d * t));
        let min_step = 0.1 * h;
        let mut t = lo;
        let mut v = at(t);
        for _ in 0..MAX_STEPS {
            if t >= hi {
                return None;
            }
            // The interpolant changes by at most sqrt(3) * (voxel differences) per metre, and
            // voxel differences are at most one voxel per voxel: |v| / 2 cannot jump a root.
            let step = (v.abs() * 0.5).max(min_step);
            let tn = Real::min(t + step, hi);
            let vn = at(tn);
            if v > 0.0 && vn <= 0.0 {
                let t = refine(&at, t, v, tn, vn, h);
                return Some((t, start + d * t));
            }
            t = tn;
            v = vn;
        }
        None
    }
}

/// Illinois regula falsi on `[a, b]` with `fa > 0 >= fb`; returns the point with the smallest
/// `|f|` seen, stopping once it is below `1e-6 h` or the bracket is below `1e-9 h`.
fn refine(
    f: &impl Fn(Real) -> Real,
    mut a: Real,
    mut fa: Real,
    mut b: Real,
    mut fb: Real,
    h: Real,
) -> Real {
    if fb == 0.0 {
        return b;
    }
    let (mut best, mut best_f) = (b, fb.abs());
    let mut side = 0i32;
    for _ in 0..100 {
        let mut t = (a * fb - b * fa) / (fb - fa);
        if !(t > a && t < b) {
            t = 0.5 * (a + b);
        }
        let ft = f(t);
        if ft.abs() < best_f {
            best = t;
            best_f = ft.abs();
        }
        if best_f < 1e-6 * h || (b - a) < 1e-9 * h {
            break;
        }
        if ft > 0.0 {
            a = t;
            fa = ft;
            if side == -1 {
                fb *= 0.5;
            }
            side = -1;
        } else {
            b = t;
            fb = ft;
            if side == 1 {
                fa *= 0.5;
            }
            side = 1;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::super::{SdfGrid, SdfParams, compute, testmesh};
    use super::*;

    /// The closed-form grid of a sphere, radius `r` at `c`, on the default frame of a 0.1 m box.
    fn analytic_sphere(dim: u32, r: f64, c: [f64; 3]) -> SdfGrid {
        let h = 0.1 / (dim - 11) as f64;
        let origin = [0, 1, 2].map(|a| c[a] - h * (dim - 1) as f64 / 2.0);
        let d = dim as usize;
        let mut values = Vec::with_capacity(d * d * d);
        for i in 0..d {
            for j in 0..d {
                for k in 0..d {
                    let p = [i, j, k].map(|v| v as f64 * h);
                    let q: f64 =
                        (0..3).map(|a| (origin[a] + p[a] - c[a]).powi(2)).sum::<f64>().sqrt();
                    values.push((q - r) as f32);
                }
            }
        }
        SdfGrid { dim, origin, voxel_size: h, values }
    }

    #[test]
    fn values_and_gradients_on_a_sphere() {
        let c = [0.01, 0.0, -0.005];
        let g = analytic_sphere(64, 0.04, c);
        let v = g.view();
        let h = g.voxel_size;
        let cp = Point3::new(c[0], c[1], c[2]);
        let mut worst_angle: f64 = 0.0;
        for s in 0..500 {
            let s = s as f64;
            let dir = Vector3::new((s * 0.7).sin(), (s * 1.3).cos(), (s * 0.37).sin()).normalize();
            // On the surface the value is ~0 (trilinear error ~h^2 / r).
            let on = cp + dir * 0.04;
            assert!(v.value(&on).abs() < 0.02 * h, "value {}", v.value(&on));
            // Off the surface the gradient points radially with unit length.
            let p = cp + dir * (0.02 + 0.02 * (s * 0.1).sin().abs());
            let (val, grad) = v.value_and_gradient(&p);
            assert!((val - v.value(&p)).abs() < 1e-12);
            let ang = grad.normalize().dot(&dir).clamp(-1.0, 1.0).acos();
            // The interpolant's gradient turns within a cell by up to about h / rho radians.
            let rho = (p - cp).norm();
            worst_angle = worst_angle.max(ang / (h / rho));
            assert!((grad.norm() - 1.0).abs() < 0.05, "gradient norm {}", grad.norm());
        }
        assert!(worst_angle < 0.9, "worst angle {worst_angle} h / rho");
        // Gradient matches finite differences of the value inside a cell.
        let p = Point3::new(0.013, 0.0021, -0.0107);
        let e = 1e-7;
        let fd = Vector3::new(
            (v.value(&(p + Vector3::x() * e)) - v.value(&(p - Vector3::x() * e))) / (2.0 * e),
            (v.value(&(p + Vector3::y() * e)) - v.value(&(p - Vector3::y() * e))) / (2.0 * e),
            (v.value(&(p + Vector3::z() * e)) - v.value(&(p - Vector3::z() * e))) / (2.0 * e),
        );
        assert!((fd - v.gradient(&p)).norm() < 1e-5, "{fd} vs {}", v.gradient(&p));
    }

    #[test]
    fn zero_crossings_land_on_the_sphere() {
        let c = [0.0, 0.002, 0.001];
        let r = 0.045;
        let g = analytic_sphere(100, r, c);
        let v = g.view();
        let h = g.voxel_size;
        let cp = Point3::new(c[0], c[1], c[2]);
        for s in 0..300 {
            let s = s as f64;
            let dir = Vector3::new((s * 0.9).sin(), (s * 0.41).cos(), (s * 1.7).sin()).normalize();
            // From outside the grid towards a point inside the sphere, off-centre.
            let target = cp + Vector3::new((s * 0.3).cos(), (s * 0.5).sin(), 0.2) * 0.01;
            let start = target - dir * 0.3;
            let (t, q) = v.find_zero_crossing(&start, &dir, 1.0).expect("ray hits the sphere");
            assert!((start + dir * t - q).norm() < 1e-12);
            let radial = (q - cp).norm() - r;
            assert!(radial.abs() < 0.01 * h, "contact off the sphere by {} voxels", radial / h);
            assert!(v.value(&q).abs() < 1e-4 * h);
            // The entering crossing, not the exit.
            assert!((q - start).norm() < (target - start).norm());
        }
        // From inside: marches out and finds nothing more along a ray that leaves.
        assert!(v.find_zero_crossing(&cp, &Vector3::x(), 1.0).is_none());
        // A ray that misses.
        let miss = v.find_zero_crossing(&Point3::new(0.0, 0.3, 0.0), &Vector3::x(), 1.0);
        assert!(miss.is_none());
        // Too short a ray.
        assert!(v.find_zero_crossing(&Point3::new(-0.2, 0.0, 0.0), &Vector3::x(), 0.1).is_none());
        // Degenerate input never panics.
        assert!(v.find_zero_crossing(&cp, &Vector3::zeros(), 1.0).is_none());
        assert!(v.find_zero_crossing(&cp, &Vector3::new(f64::NAN, 0.0, 0.0), 1.0).is_none());
        assert!(
            v.find_zero_crossing(&Point3::new(f64::NAN, 0.0, 0.0), &Vector3::x(), 1.0).is_none()
        );
        assert!(v.find_zero_crossing(&cp, &Vector3::x(), f64::NAN).is_none());
    }

    #[test]
    fn outside_and_non_finite_queries() {
        let g = analytic_sphere(40, 0.04, [0.0; 3]);
        let v = g.view();
        let h = g.voxel_size;
        let far = Point3::new(1.0, -2.0, 0.5);
        let val = v.value(&far);
        assert!(val > 0.0 && val.is_finite());
        // Continuous across the box face, and growing outward.
        let edge = g.origin[0];
        let a = v.value(&Point3::new(edge + 1e-9, 0.0, 0.0));
        let b = v.value(&Point3::new(edge - 1e-9, 0.0, 0.0));
        assert!((a - b).abs() < 1e-6);
        assert!(v.value(&Point3::new(edge - h, 0.0, 0.0)) > b);
        let (_, gr) = v.value_and_gradient(&Point3::new(edge - h, 0.0, 0.0));
        assert!(gr.x < -0.99);
        for p in [
            Point3::new(f64::NAN, 0.0, 0.0),
            Point3::new(0.0, f64::INFINITY, 0.0),
            Point3::new(0.0, 0.0, f64::NEG_INFINITY),
        ] {
            assert!(v.value(&p) > 0.0);
            let (val, gr) = v.value_and_gradient(&p);
            assert!(val > 0.0 && gr == Vector3::zeros());
        }
        assert_eq!(v.at(40, 0, 0), f32::INFINITY);
    }

    #[test]
    fn archived_values_read_without_copy() {
        let g = analytic_sphere(24, 0.04, [0.0; 3]);
        let bytes = rkyv::to_bytes::<rkyv::rancor::Error>(&g.values).unwrap();
        let archived =
            rkyv::access::<rkyv::Archived<Vec<f32>>, rkyv::rancor::Error>(&bytes).unwrap();
        let av = SdfView::new(g.dim, g.origin, g.voxel_size, archived.as_slice()).unwrap();
        let pv = g.view();
        for s in 0..200 {
            let s = s as f64;
            let p = Point3::new(
                (s * 0.3).sin() * 0.06,
                (s * 0.7).cos() * 0.06,
                (s * 0.11).sin() * 0.06,
            );
            assert_eq!(av.value(&p).to_bits(), pv.value(&p).to_bits());
            assert_eq!(av.gradient(&p), pv.gradient(&p));
        }
        assert!(matches!(
            SdfView::new(25, g.origin, g.voxel_size, &g.values[..]),
            Err(SdfError::ValuesLength { .. })
        ));
        assert!(SdfView::new(24, g.origin, -1.0, &g.values[..]).is_err());
        // A grid whose values were truncated reads as far away instead of panicking.
        let mut short = g.clone();
        short.values.truncate(100);
        assert!(short.view().value(&Point3::new(0.0, 0.0, 0.0)) > 0.0);
    }

    #[test]
    fn mesh_grid_is_zero_on_the_surface() {
        let m = testmesh::icosphere(4, 0.045, [0.0; 3]);
        let g = compute(&m, &SdfParams { dim: 64, padding: 5 }).unwrap();
        let v = g.view();
        let h = g.voxel_size;
        for p in m.vertices.iter().step_by(7) {
            assert!(v.value(p).abs() < 0.05 * h, "{}", v.value(p) / h);
        }
        // Rays through the mesh grid land within tessellation + interpolation error.
        for s in 0..100 {
            let s = s as f64;
            let dir = Vector3::new((s * 0.9).sin(), (s * 0.41).cos(), (s * 1.7).sin()).normalize();
            let (_, q) = v.find_zero_crossing(&(Point3::origin() - dir * 0.2), &dir, 1.0).unwrap();
            assert!(((q.coords.norm() - 0.045) / h).abs() < 0.05);
        }
    }
}

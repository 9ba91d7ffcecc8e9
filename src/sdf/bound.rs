//! Small, cache-resident bounds of a grid's values, for searches that mostly need to know
//! whether a point is near the surface or not (the approach stage's hand walks).
//!
//! The grid is cut into blocks of [`BLOCK`]^3 trilinear cells; each block keeps the floor of the
//! smallest and the ceiling of the largest of its corner values, in units of `h / 2`, as two
//! `i8` (saturated: a lower code past the top and an upper code past the bottom still bound,
//! so the bottom lower code and the top upper code mean no bound). Any point's [`SdfView::value`] is a convex combination of its cell's
//! eight corners, plus the point's distance to the box when it lies outside, so it lies between
//! its block's two bounds (each plus that distance). A 100^3 grid's bounds take 250 KB, against
//! 4 MB of values: they stay in the L2 cache, and a byte answers what would otherwise take
//! eight scattered loads and an interpolation. A caller that only compares the value with a
//! threshold can skip the exact lookup whenever a bound already decides the comparison, and
//! gets exactly the answer the lookup would have given.

use crate::math::{Point3, Real};

use super::{GridValues, SdfView};

/// Trilinear cells per block along each axis.
pub const BLOCK: usize = 2;
/// Bound units per voxel (`i8` steps of half a voxel: -64 to +63.5 voxels).
const STEPS: f64 = 2.0;

/// Per-block lower and upper bounds of an [`SdfView`]'s values.
#[derive(Clone, Debug)]
pub struct Bounds {
    /// Blocks along each axis: `ceil((dim - 1) / BLOCK)`.
    blocks: usize,
    /// Block `(a, b, c)`'s lower and upper codes at `(a * blocks + b) * blocks + c`, in
    /// `h / STEPS`.
    codes: Vec<[i8; 2]>,
    /// Metres per code step.
    step: Real,
}

/// One block's running minimum and maximum; a NaN corner (a damaged grid, whose `value` is
/// then `+inf`) makes the maximum `+inf`, and `min` skips it.
#[derive(Clone, Copy)]
struct Range {
    lo: f32,
    hi: f32,
}

impl Range {
    const EMPTY: Range = Range { lo: f32::INFINITY, hi: f32::NEG_INFINITY };
    #[inline]
    fn add(self, v: f32) -> Range {
        let hi = if v.is_nan() { f32::INFINITY } else { self.hi.max(v) };
        Range { lo: self.lo.min(v), hi }
    }
    #[inline]
    fn join(self, o: Range) -> Range {
        Range { lo: self.lo.min(o.lo), hi: self.hi.max(o.hi) }
    }
}

impl Bounds {
    /// The bounds of `view` (one pass over its values).
    pub fn new<V: ?Sized + GridValues>(view: &SdfView<'_, V>) -> Bounds {
        let d = view.dim() as usize;
        let cells = d - 1;
        let blocks = cells.div_ceil(BLOCK);
        let step = view.voxel_size() / STEPS;
        // The range over each block's corner span [BLOCK a, BLOCK a + BLOCK] (clipped to the
        // grid) along k, then j, then i: three separable passes.
        let span = |b: usize| (b * BLOCK, (b * BLOCK + BLOCK).min(cells));
        let values = view.values();
        // Pass 1: along k, every (i, j) row: d * d * blocks.
        let mut along_k = vec![Range::EMPTY; d * d * blocks];
        for row in 0..d * d {
            for c in 0..blocks {
                let (lo, hi) = span(c);
                let mut m = Range::EMPTY;
                for k in lo..=hi {
                    m = m.add(values.get(row * d + k));
                }
                along_k[row * blocks + c] = m;
            }
        }
        // Pass 2: along j: d * blocks * blocks.
        let mut along_j = vec![Range::EMPTY; d * blocks * blocks];
        for i in 0..d {
            for b in 0..blocks {
                let (lo, hi) = span(b);
                for c in 0..blocks {
                    let mut m = Range::EMPTY;
                    for j in lo..=hi {
                        m = m.join(along_k[(i * d + j) * blocks + c]);
                    }
                    along_j[(i * blocks + b) * blocks + c] = m;
                }
            }
        }
        // Pass 3: along i, then the codes.
        let mut codes = vec![[0i8; 2]; blocks * blocks * blocks];
        for a in 0..blocks {
            let (lo, hi) = span(a);
            for b in 0..blocks {
                for c in 0..blocks {
                    let mut m = Range::EMPTY;
                    for i in lo..=hi {
                        m = m.join(along_j[(i * blocks + b) * blocks + c]);
                    }
                    codes[(a * blocks + b) * blocks + c] =
                        [lower_code(m.lo as Real, step), upper_code(m.hi as Real, step)];
                }
            }
        }
        Bounds { blocks, codes, step }
    }

    /// A lower and an upper bound of `view.value(p)` (`view` being the grid this was made
    /// from): both `+inf` for a non-finite point, as the value is.
    #[inline]
    pub fn at<V: ?Sized + GridValues>(&self, view: &SdfView<'_, V>, p: &Point3) -> (Real, Real) {
        if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
            return (Real::INFINITY, Real::INFINITY);
        }
        let (base, outside) = view.cell_and_outside(p);
        let b = |a: usize| (base[a] / BLOCK).min(self.blocks - 1);
        let i = (b(0) * self.blocks + b(1)) * self.blocks + b(2);
        match self.codes.get(i) {
            Some(&[lo, hi]) => {
                let lo = if lo == i8::MIN { Real::NEG_INFINITY } else { lo as Real * self.step };
                let hi = if hi == i8::MAX { Real::INFINITY } else { hi as Real * self.step };
                (lo + outside, hi + outside)
            }
            None => (Real::NEG_INFINITY, Real::INFINITY),
        }
    }
}

/// The largest code whose value is at most `m` (saturated into `i8`), kept a millionth of a step
/// below `m` so that the interpolation's rounding (far smaller) cannot fall under it. `min`
/// skips NaN, so `m` is never NaN from a grid; the arm is there for completeness.
fn lower_code(m: Real, step: Real) -> i8 {
    if m.is_nan() {
        return i8::MAX;
    }
    let q = (m / step - 1e-6).floor();
    q.clamp(i8::MIN as Real, i8::MAX as Real) as i8
}

/// The smallest code whose value is at least `m`, a millionth of a step above it; `i8::MAX`
/// (no bound) for anything from 63 steps up, `+inf` and NaN included.
fn upper_code(m: Real, step: Real) -> i8 {
    let q = (m / step + 1e-6).ceil();
    if !(q < i8::MAX as Real) {
        return i8::MAX;
    }
    q.max(i8::MIN as Real) as i8
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vector3;
    use rand::{RngExt, SeedableRng};

    /// The signed distance to a sphere of `radius` about the origin on a `d^3` grid over
    /// `[-0.5, 0.5]^3`, and the grid's voxel size.
    fn sphere(d: usize, radius: f64) -> (Vec<f32>, f64) {
        let h = 1.0 / (d - 1) as f64;
        let mut v = vec![0f32; d * d * d];
        for i in 0..d {
            for j in 0..d {
                for k in 0..d {
                    let p = Vector3::new(i as f64, j as f64, k as f64) * h - Vector3::repeat(0.5);
                    v[(i * d + j) * d + k] = (p.norm() - radius) as f32;
                }
            }
        }
        (v, h)
    }

    /// A uniform point in `[-half, half]^3`.
    fn random_point(rng: &mut rand_chacha::ChaCha8Rng, half: f64) -> Point3 {
        Point3::new(
            rng.random_range(-half..half),
            rng.random_range(-half..half),
            rng.random_range(-half..half),
        )
    }

    #[test]
    fn the_bound_never_exceeds_the_value_and_is_tight_near_the_surface() {
        // A sphere of radius 0.3 on a 41^3 grid over [-0.5, 0.5]^3 (h = 0.025), probed at
        // random points inside and outside the box.
        let (v, h) = sphere(41, 0.3);
        let view = SdfView::new(41, [-0.5; 3], h, &v[..]).unwrap();
        let bounds = Bounds::new(&view);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut worst_gap: f64 = 0.0;
        for _ in 0..200_000 {
            let p = random_point(&mut rng, 0.7);
            let ((b, t), x) = (bounds.at(&view, &p), view.value(&p));
            assert!(b <= x, "{p:?}: lower bound {b} over value {x}");
            assert!(t >= x, "{p:?}: upper bound {t} under value {x}");
            // Everywhere, outside the box too (both bounds carry the distance to it).
            worst_gap = worst_gap.max(x - b).max(t - x);
        }
        // A block spans 2 cells (diagonal 2 sqrt 3 h) plus a code step and the safety step.
        assert!(worst_gap < (2.0 * 3f64.sqrt() + 1.0) * h, "{worst_gap}");
        let nan = bounds.at(&view, &Point3::new(f64::NAN, 0.0, 0.0));
        assert_eq!(nan, (f64::INFINITY, f64::INFINITY));
    }

    #[test]
    fn deep_inside_the_range_ends_the_lower_bound_is_none() {
        // A sphere of radius 0.45 on a 161^3 grid (h = 1/160): its centre is 72 voxels deep,
        // past the lower codes' -64: there the bound must say nothing rather than -64 voxels.
        let (v, h) = sphere(161, 0.45);
        let view = SdfView::new(161, [-0.5; 3], h, &v[..]).unwrap();
        let bounds = Bounds::new(&view);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
        for _ in 0..20_000 {
            let p = random_point(&mut rng, 0.1);
            let ((b, t), x) = (bounds.at(&view, &p), view.value(&p));
            assert!(b <= x && x <= t, "{p:?}: {b} <= {x} <= {t}");
        }
        assert_eq!(bounds.at(&view, &Point3::origin()).0, f64::NEG_INFINITY);
    }

    #[test]
    fn far_values_saturate_outward_and_nan_is_no_bound() {
        assert_eq!(lower_code(1e9, 0.001), i8::MAX);
        assert_eq!(lower_code(-1e9, 0.001), i8::MIN);
        assert!((lower_code(0.0105, 0.001) as f64) * 0.001 <= 0.0105);
        assert_eq!(lower_code(f64::NAN, 0.001), i8::MAX);
        assert_eq!(upper_code(1e9, 0.001), i8::MAX);
        assert_eq!(upper_code(f64::INFINITY, 0.001), i8::MAX);
        assert_eq!(upper_code(f64::NAN, 0.001), i8::MAX);
        assert_eq!(upper_code(-1e9, 0.001), i8::MIN);
        assert!((upper_code(0.0105, 0.001) as f64) * 0.001 >= 0.0105);
        assert!((upper_code(-0.0105, 0.001) as f64) * 0.001 >= -0.0105);
    }
}

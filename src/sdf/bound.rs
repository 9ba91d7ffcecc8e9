//! A small, cache-resident lower bound of a grid's values, for searches that mostly need to
//! know that a point is *not* near the surface (the approach stage's hand walks).
//!
//! The grid is cut into blocks of [`BLOCK`]^3 trilinear cells; each block keeps the floor of
//! the smallest of its corner values, in units of `h / 2`, as an `i8` (saturated, so a value
//! beyond the range still bounds from below). Any point's [`SdfView::value`] is a convex
//! combination of its cell's eight corners (plus a non-negative distance outside the box), so
//! it is at least its block's bound. A 100^3 grid's bound is 125 KB, against 4 MB of values:
//! it stays in the L2 cache, and one byte answers what would otherwise take eight scattered
//! loads and an interpolation. A caller that only compares the value with a threshold can
//! skip the exact lookup whenever the bound already clears it, and gets exactly the answer the
//! lookup would have given.

use crate::math::{Point3, Real};

use super::{GridValues, SdfView};

/// Trilinear cells per block along each axis.
pub const BLOCK: usize = 2;
/// Bound units per voxel (`i8` steps of half a voxel: -64 to +63.5 voxels).
const STEPS: f64 = 2.0;

/// Per-block lower bounds of an [`SdfView`]'s values.
#[derive(Clone, Debug)]
pub struct LowerBound {
    /// Blocks along each axis: `ceil((dim - 1) / BLOCK)`.
    blocks: usize,
    /// The bound of block `(a, b, c)` at `(a * blocks + b) * blocks + c`, in `h / STEPS`.
    codes: Vec<i8>,
    /// Metres per code step.
    step: Real,
}

impl LowerBound {
    /// The bounds of `view` (one pass over its values).
    pub fn new<V: ?Sized + GridValues>(view: &SdfView<'_, V>) -> LowerBound {
        let d = view.dim() as usize;
        let cells = d - 1;
        let blocks = cells.div_ceil(BLOCK);
        let step = view.voxel_size() / STEPS;
        // The minimum over each block's corner range [BLOCK a, BLOCK a + BLOCK] (clipped to
        // the grid) along k, then j, then i: three separable passes of running minima.
        let span = |b: usize| (b * BLOCK, (b * BLOCK + BLOCK).min(cells));
        let values = view.values();
        // Pass 1: along k, every (i, j) row: d * d * blocks.
        let mut along_k = vec![f32::INFINITY; d * d * blocks];
        for row in 0..d * d {
            for c in 0..blocks {
                let (lo, hi) = span(c);
                let mut m = f32::INFINITY;
                for k in lo..=hi {
                    m = m.min(values.get(row * d + k));
                }
                along_k[row * blocks + c] = m;
            }
        }
        // Pass 2: along j: d * blocks * blocks.
        let mut along_j = vec![f32::INFINITY; d * blocks * blocks];
        for i in 0..d {
            for b in 0..blocks {
                let (lo, hi) = span(b);
                for c in 0..blocks {
                    let mut m = f32::INFINITY;
                    for j in lo..=hi {
                        m = m.min(along_k[(i * d + j) * blocks + c]);
                    }
                    along_j[(i * blocks + b) * blocks + c] = m;
                }
            }
        }
        // Pass 3: along i, then the codes.
        let mut codes = vec![0i8; blocks * blocks * blocks];
        for a in 0..blocks {
            let (lo, hi) = span(a);
            for b in 0..blocks {
                for c in 0..blocks {
                    let mut m = f32::INFINITY;
                    for i in lo..=hi {
                        m = m.min(along_j[(i * blocks + b) * blocks + c]);
                    }
                    codes[(a * blocks + b) * blocks + c] = code(m as Real, step);
                }
            }
        }
        LowerBound { blocks, codes, step }
    }

    /// A lower bound of `view.value(p)` (`view` being the grid this was made from): `+inf` for
    /// a non-finite point, as the value is.
    #[inline]
    pub fn at<V: ?Sized + GridValues>(&self, view: &SdfView<'_, V>, p: &Point3) -> Real {
        if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
            return Real::INFINITY;
        }
        let base = view.cell_of(p);
        let b = |a: usize| (base[a] / BLOCK).min(self.blocks - 1);
        let i = (b(0) * self.blocks + b(1)) * self.blocks + b(2);
        self.codes.get(i).map_or(Real::NEG_INFINITY, |&c| c as Real * self.step)
    }
}

/// The largest code whose value is at most `m` (saturated into `i8`), kept a millionth of a step
/// below `m` so that the interpolation's rounding (far smaller) cannot fall under it. A cell
/// with a NaN corner (a damaged grid) has `value` `+inf`, and `min` skips NaN, so `m` is never
/// NaN from a grid; the arm is there for completeness.
fn code(m: Real, step: Real) -> i8 {
    if m.is_nan() {
        return i8::MAX;
    }
    let q = (m / step - 1e-6).floor();
    q.clamp(i8::MIN as Real, i8::MAX as Real) as i8
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vector3;
    use rand::{RngExt, SeedableRng};

    #[test]
    fn the_bound_never_exceeds_the_value_and_is_tight_near_the_surface() {
        // A sphere of radius 0.3 on a 41^3 grid over [-0.5, 0.5]^3 (h = 0.025), probed at
        // random points inside and outside the box.
        let d = 41usize;
        let h = 1.0 / (d - 1) as f64;
        let o = [-0.5; 3];
        let mut v = vec![0f32; d * d * d];
        for i in 0..d {
            for j in 0..d {
                for k in 0..d {
                    let p = Vector3::new(i as f64, j as f64, k as f64) * h + Vector3::from(o);
                    v[(i * d + j) * d + k] = (p.norm() - 0.3) as f32;
                }
            }
        }
        let view = SdfView::new(d as u32, o, h, &v[..]).unwrap();
        let lb = LowerBound::new(&view);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut worst_gap: f64 = 0.0;
        for _ in 0..200_000 {
            let p = Point3::new(
                rng.random_range(-0.7..0.7),
                rng.random_range(-0.7..0.7),
                rng.random_range(-0.7..0.7),
            );
            let (b, x) = (lb.at(&view, &p), view.value(&p));
            assert!(b <= x, "{p:?}: bound {b} over value {x}");
            if x.abs() < 0.05 && p.coords.abs().max() < 0.5 {
                worst_gap = worst_gap.max(x - b);
            }
        }
        // A block spans 2 cells (diagonal 2 sqrt 3 h) plus a code step and the safety step.
        assert!(worst_gap < (2.0 * 3f64.sqrt() + 1.0) * h, "{worst_gap}");
        assert_eq!(lb.at(&view, &Point3::new(f64::NAN, 0.0, 0.0)), f64::INFINITY);
    }

    #[test]
    fn far_values_saturate_downward_and_nan_is_no_bound() {
        assert_eq!(code(1e9, 0.001), i8::MAX);
        assert_eq!(code(-1e9, 0.001), i8::MIN);
        assert!((code(0.0105, 0.001) as f64) * 0.001 <= 0.0105);
        assert_eq!(code(f64::NAN, 0.001), i8::MAX);
    }
}

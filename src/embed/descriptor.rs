//! A model-free baseline shape descriptor: the D2 shape distribution of Osada et al. 2002
//! ("Shape distributions"), to measure the CNN embedding against.
//!
//! D2 is the histogram of the distances between random pairs of points drawn uniformly (by area)
//! on the surface. Distances are divided by their own mean, which makes the descriptor invariant
//! to scale as well as to rigid motion, and binned over `[0, D2_RANGE)` mean distances into
//! [`D2_BINS`] = 100 bins (larger ratios fall in the last bin); the histogram sums to 1. It has
//! the embedding's shape (100 values compared by Euclidean distance), so the same index and
//! evaluation serve both.

use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::math::{Point3, Real};
use crate::mesh::TriMesh;

/// Number of histogram bins, equal to the embedding dimension.
pub const D2_BINS: usize = 100;
/// Default number of point pairs.
pub const D2_PAIRS: usize = 65_536;
/// The histogram spans `[0, D2_RANGE)` times the mean pair distance.
pub const D2_RANGE: Real = 3.0;
/// Default seed, so a mesh always gets the same descriptor.
pub const D2_SEED: u64 = 0x0d2d_2d2d;

/// Parameters of [`d2`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct D2Params {
    pub bins: usize,
    pub pairs: usize,
    pub seed: u64,
}

impl Default for D2Params {
    fn default() -> Self {
        D2Params { bins: D2_BINS, pairs: D2_PAIRS, seed: D2_SEED }
    }
}

/// The D2 descriptor of `mesh` with a generator seeded by `params.seed`.
pub fn d2(mesh: &TriMesh, params: &D2Params) -> Vec<f32> {
    d2_with_rng(mesh, params.bins, params.pairs, &mut ChaCha8Rng::seed_from_u64(params.seed))
}

/// The D2 descriptor of `mesh` from `pairs` point pairs drawn with `rng`. A mesh without area (or
/// no pairs) gives an all-zero histogram.
pub fn d2_with_rng(mesh: &TriMesh, bins: usize, pairs: usize, rng: &mut impl Rng) -> Vec<f32> {
    let mut hist = vec![0.0f32; bins];
    // Cumulative face areas for area-weighted face choice.
    let mut cdf = Vec::with_capacity(mesh.faces.len());
    let mut total = 0.0;
    for f in 0..mesh.faces.len() {
        let [a, b, c] = mesh.triangle(f);
        total += 0.5 * (b - a).cross(&(c - a)).norm();
        cdf.push(total);
    }
    if total.is_nan() || total <= 0.0 || bins == 0 || pairs == 0 {
        return hist;
    }
    let sample = |rng: &mut dyn FnMut() -> Real| -> Point3 {
        let target = rng() * total;
        let f = cdf.partition_point(|&c| c <= target).min(cdf.len() - 1);
        let [a, b, c] = mesh.triangle(f);
        // Uniform barycentric sample (Osada et al. eq. 1).
        let (r1, r2) = (rng().sqrt(), rng());
        Point3::from(a.coords * (1.0 - r1) + b.coords * (r1 * (1.0 - r2)) + c.coords * (r1 * r2))
    };
    let mut uniform = || rng.random::<Real>();
    let dists: Vec<Real> =
        (0..pairs).map(|_| (sample(&mut uniform) - sample(&mut uniform)).norm()).collect();
    let mean = dists.iter().sum::<Real>() / pairs as Real;
    if mean.is_nan() || mean <= 0.0 {
        hist[0] = 1.0;
        return hist;
    }
    let scale = bins as Real / (D2_RANGE * mean);
    for d in dists {
        hist[((d * scale) as usize).min(bins - 1)] += 1.0;
    }
    for h in &mut hist {
        *h /= pairs as f32;
    }
    hist
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{UnitQuaternion, Vector3};

    fn box_mesh(sx: Real, sy: Real, sz: Real) -> TriMesh {
        crate::sdf::testmesh::subdivided_box([0.0; 3], [sx, sy, sz], 1)
    }

    fn l1(a: &[f32], b: &[f32]) -> f32 {
        a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum()
    }

    #[test]
    fn invariant_to_rigid_motion_and_scale() {
        let mesh = box_mesh(1.0, 2.0, 0.5);
        let base = d2(&mesh, &D2Params::default());
        assert_eq!(base.len(), D2_BINS);
        assert!((base.iter().sum::<f32>() - 1.0).abs() < 1e-4);
        let q = UnitQuaternion::from_axis_angle(
            &nalgebra::Unit::new_normalize(Vector3::new(0.3, -0.5, 0.8)),
            1.1,
        );
        let moved = TriMesh::new(
            mesh.vertices.iter().map(|p| q * (p * 3.0) + Vector3::new(5.0, -1.0, 2.0)).collect(),
            mesh.faces.clone(),
        );
        // Same seed: the same faces and barycentric coordinates, so only rounding differs.
        let same = d2(&moved, &D2Params::default());
        assert!(l1(&base, &same) < 1e-3, "l1 {}", l1(&base, &same));
        // Another seed: only sampling noise differs.
        let other = d2(&moved, &D2Params { seed: 7, ..D2Params::default() });
        assert!(l1(&base, &other) < 0.1, "l1 {}", l1(&base, &other));
        // A different shape is clearly farther.
        let cube = d2(&box_mesh(1.0, 1.0, 1.0), &D2Params::default());
        assert!(l1(&base, &cube) > 3.0 * l1(&base, &other));
    }

    #[test]
    fn empty_mesh_gives_zeros() {
        assert!(d2(&TriMesh::default(), &D2Params::default()).iter().all(|&h| h == 0.0));
    }
}

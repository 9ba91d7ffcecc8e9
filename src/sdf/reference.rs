//! Brute-force answers for tests: exact distance over every triangle, and the generalized
//! winding number as the plain sum of every triangle's solid angle (van Oosterom–Strackee).
//! Slow (cells x faces); meant for grids of about 32^3.

use rayon::prelude::*;

use crate::math::Point3;
use crate::mesh::TriMesh;

use super::{SdfError, SdfGrid, SdfParams, grid_frame, triangle, validate};

#[inline]
fn arr(p: &Point3) -> [f64; 3] {
    [p.x, p.y, p.z]
}

/// Exact unsigned distance from `p` to the nearest triangle of `mesh` (`inf` without faces).
pub fn distance(mesh: &TriMesh, p: &Point3) -> f64 {
    let q = arr(p);
    (0..mesh.faces.len())
        .map(|f| {
            let [a, b, c] = mesh.triangle(f);
            triangle::distance_squared(q, arr(&a), arr(&b), arr(&c))
        })
        .fold(f64::INFINITY, f64::min)
        .sqrt()
}

/// Generalized winding number at `p`: the sum of exact solid angles over `4 pi`.
pub fn winding_number(mesh: &TriMesh, p: &Point3) -> f64 {
    let q = arr(p);
    let s: f64 = (0..mesh.faces.len())
        .map(|f| {
            let [a, b, c] = mesh.triangle(f);
            triangle::solid_angle(q, arr(&a), arr(&b), arr(&c))
        })
        .sum();
    s / (4.0 * std::f64::consts::PI)
}

/// Signed distance: [`distance`], negative where [`winding_number`] exceeds 0.5.
pub fn signed_distance(mesh: &TriMesh, p: &Point3) -> f64 {
    let d = distance(mesh, p);
    if winding_number(mesh, p) > 0.5 { -d } else { d }
}

/// The grid [`super::compute`] would build, by brute force at every cell (parallel over cells).
pub fn reference_grid(mesh: &TriMesh, params: &SdfParams) -> Result<SdfGrid, SdfError> {
    validate(mesh)?;
    let (origin, h) = grid_frame(mesh, params)?;
    let d = params.dim as usize;
    let values = (0..d * d * d)
        .into_par_iter()
        .map(|n| {
            let (i, j, k) = (n / (d * d), (n / d) % d, n % d);
            let p = Point3::new(
                origin[0] + h * i as f64,
                origin[1] + h * j as f64,
                origin[2] + h * k as f64,
            );
            signed_distance(mesh, &p) as f32
        })
        .collect();
    Ok(SdfGrid { dim: params.dim, origin, voxel_size: h, values })
}

#[cfg(test)]
mod tests {
    use super::super::testmesh;
    use super::*;

    #[test]
    fn sphere_reference() {
        let m = testmesh::icosphere(2, 1.0, [0.0; 3]);
        assert!(m.signed_volume() > 0.0, "test icosphere faces outward");
        assert!((winding_number(&m, &Point3::origin()) - 1.0).abs() < 1e-9);
        assert!(winding_number(&m, &Point3::new(2.0, 0.0, 0.0)).abs() < 1e-9);
        let d = signed_distance(&m, &Point3::origin());
        assert!(d < -0.95 && d > -1.0, "{d}");
        let d = signed_distance(&m, &Point3::new(0.0, 0.0, 3.0));
        assert!((d - 2.0).abs() < 1e-12, "{d}");
    }

    #[test]
    fn reference_grid_frame_and_errors() {
        let m = testmesh::subdivided_box([0.0; 3], [0.1, 0.05, 0.02], 1);
        let g = reference_grid(&m, &SdfParams { dim: 16, padding: 5 }).unwrap();
        assert!((g.voxel_size - 0.1 / 5.0).abs() < 1e-15);
        assert!(g.at(0, 0, 0) > 0.0);
        assert!(matches!(
            reference_grid(&TriMesh::default(), &SdfParams::default()),
            Err(SdfError::EmptyMesh)
        ));
    }
}

//! Signed distance grids (DESIGN 2.2): building a `dim^3` grid from a [`TriMesh`], and reading
//! values, gradients and ray contacts from it without copying the values.
//!
//! **Grid convention** (the same as the peers in `shared/peers`, so grids compare value by
//! value): cubic voxels of size `h = max bbox extent / (dim - 1 - 2 * padding)`, voxel centres at
//! `origin + h * (i, j, k)` with `origin = bbox_centre - h * (dim - 1) / 2`, values indexed
//! `[i][j][k]` for `(x, y, z)` in C order (`k` fastest), metres, positive outside, negative
//! inside.
//!
//! **How [`compute`] works.** Distance and sign are computed separately, in voxel coordinates:
//!
//! - *Distance* (`band.rs`): every triangle is rasterised into the cells within 3.25 voxels of
//!   it (a vectorised kernel, AVX2 when the CPU has it), giving the exact distance there: the
//!   true nearest triangle of such a cell always visits it. Closest surface points are then
//!   propagated outward by eight octant sweeps, so farther cells hold the distance to a real
//!   surface point, at most a fraction of a voxel above the truth (0.25 voxel worst seen, inside
//!   spheres; the contract is 0.5).
//! - *Sign* (`sign.rs`): the generalized winding number `w` (inside iff `w > 0.5`), robust to
//!   holes, cracks, flipped and duplicated faces. It is split into exact integer column
//!   crossings plus a remainder that is smooth away from boundary edges; the remainder comes
//!   from fast winding numbers (Barill et al. 2018, [`Bvh`]) at block corners, and cells where
//!   that could be wrong get their own exact evaluation. For a closed mesh that is a few
//!   thousand evaluations per grid.
//!
//! The work runs on the ambient rayon pool; results are bit-identical for any thread count.
//! Memory is about 24 bytes per cell while building.
//!
//! Uses `math` and `mesh` only.

// Negated comparisons (`!(a <= b)`) are deliberate: they are true for NaN too. Index loops over
// 0..3 mirror the formulas they implement.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

mod band;
pub mod bound;
mod bvh;
pub mod compact;
pub mod io;
mod query;
pub mod reference;
mod sign;
mod simd;
mod triangle;

pub use bvh::Bvh;
pub use query::{GridValues, SdfView};

use crate::math::{Point3, Real};
use crate::mesh::TriMesh;

/// Largest supported `dim` (a 1024^3 build needs about 24 GiB).
pub const MAX_DIM: u32 = 1024;

/// How to lay the grid over a mesh.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SdfParams {
    /// Cells along each axis.
    pub dim: u32,
    /// Cells between the bounding box and the grid border along the longest axis.
    pub padding: u32,
}

impl Default for SdfParams {
    /// 100^3 cells with 5 cells of padding, the paper's grid.
    fn default() -> Self {
        SdfParams { dim: 100, padding: 5 }
    }
}

/// A `dim^3` signed distance grid (see the module comment for the convention).
#[derive(Clone, Debug, PartialEq)]
pub struct SdfGrid {
    pub dim: u32,
    /// Centre of voxel `(0, 0, 0)`, metres.
    pub origin: [f64; 3],
    /// Voxel edge, metres.
    pub voxel_size: f64,
    /// `dim^3` values, `[i][j][k]`, `k` fastest; metres, negative inside.
    pub values: Vec<f32>,
}

/// Why a grid could not be built or viewed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SdfError {
    #[error("mesh has no faces; an SDF needs at least one triangle")]
    EmptyMesh,
    #[error(
        "grid dimension {dim} leaves no interior with {padding} cells of padding; use a dimension of at least {min} or less padding"
    )]
    DimTooSmall { dim: u32, padding: u32, min: u32 },
    #[error("grid dimension {dim} is above the supported maximum {max}")]
    DimTooLarge { dim: u32, max: u32 },
    #[error("mesh bounding box has zero extent; all vertices coincide")]
    DegenerateBounds,
    #[error(
        "mesh bounding box spans {0:e} m, beyond what a grid of f32 distances can hold; check the mesh's units or whether it is flat"
    )]
    ExtentOutOfRange(f64),
    #[error("vertex {index} has a non-finite coordinate; clean the mesh first")]
    NonFiniteVertex { index: usize },
    #[error("face {face} refers to vertex {vertex} but the mesh has {count} vertices")]
    BadFaceIndex { face: usize, vertex: u32, count: usize },
    #[error("grid has {found} values but dimension {dim} needs {expected}")]
    ValuesLength { dim: u32, expected: usize, found: usize },
    #[error("voxel size {0} is not a positive finite number")]
    BadVoxelSize(f64),
    #[error("grid origin {0:?} is not finite")]
    BadOrigin([f64; 3]),
}

impl SdfGrid {
    /// Flat index of cell `(i, j, k)`.
    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        let d = self.dim as usize;
        (i * d + j) * d + k
    }

    /// Value of cell `(i, j, k)`; panics outside the grid like slice indexing.
    #[inline]
    pub fn at(&self, i: usize, j: usize, k: usize) -> f32 {
        self.values[self.index(i, j, k)]
    }

    /// Centre of cell `(i, j, k)`.
    pub fn point(&self, i: usize, j: usize, k: usize) -> Point3 {
        let h = self.voxel_size;
        Point3::new(
            self.origin[0] + h * i as Real,
            self.origin[1] + h * j as Real,
            self.origin[2] + h * k as Real,
        )
    }

    /// A query view over the values (no copy).
    pub fn view(&self) -> SdfView<'_, [f32]> {
        SdfView {
            dim: self.dim,
            origin: self.origin,
            voxel_size: self.voxel_size,
            values: &self.values[..],
        }
    }
}

/// The grid frame `(origin, h)` the peers use for a bounding box.
pub fn grid_frame(mesh: &TriMesh, params: &SdfParams) -> Result<([f64; 3], f64), SdfError> {
    let min = 2 + 2 * params.padding;
    if params.dim < min {
        return Err(SdfError::DimTooSmall { dim: params.dim, padding: params.padding, min });
    }
    if params.dim > MAX_DIM {
        return Err(SdfError::DimTooLarge { dim: params.dim, max: MAX_DIM });
    }
    let bb = mesh.aabb().ok_or(SdfError::EmptyMesh)?;
    let ext = bb.extent();
    let max_ext = ext.x.max(ext.y).max(ext.z);
    if !(max_ext > 0.0) {
        return Err(SdfError::DegenerateBounds);
    }
    let h = max_ext / (params.dim - 1 - 2 * params.padding) as f64;
    // Values are f32 metres: the farthest cell (under two grid diagonals) and the voxel size must
    // both be normal f32 numbers, or the grid would hold infinities or lose every digit.
    if !(h >= f32::MIN_POSITIVE as f64 && 4.0 * h * params.dim as f64 <= f32::MAX as f64) {
        return Err(SdfError::ExtentOutOfRange(max_ext));
    }
    let c = bb.center();
    let half = h * (params.dim - 1) as f64 / 2.0;
    Ok(([c.x - half, c.y - half, c.z - half], h))
}

fn validate(mesh: &TriMesh) -> Result<(), SdfError> {
    if mesh.faces.is_empty() {
        return Err(SdfError::EmptyMesh);
    }
    if let Some(index) = mesh.vertices.iter().position(|v| !v.coords.iter().all(|c| c.is_finite()))
    {
        return Err(SdfError::NonFiniteVertex { index });
    }
    let count = mesh.vertices.len();
    for (face, f) in mesh.faces.iter().enumerate() {
        if let Some(&vertex) = f.iter().find(|&&v| v as usize >= count) {
            return Err(SdfError::BadFaceIndex { face, vertex, count });
        }
    }
    Ok(())
}

/// Builds the signed distance grid of `mesh` (see the module comment).
pub fn compute(mesh: &TriMesh, params: &SdfParams) -> Result<SdfGrid, SdfError> {
    validate(mesh)?;
    let (origin, h) = grid_frame(mesh, params)?;
    let dim = params.dim as usize;
    let tris = voxel_triangles(mesh, origin, h);
    let mut field = band::rasterize(&tris, dim);
    band::propagate(&mut field, dim);
    let bins = band::bin_by_slab(&tris, dim, 0.5);
    let cross = sign::crossings(&tris, dim, &bins);
    drop(bins);
    // Before the tree, which takes the triangles over: the edge list is transient but large.
    let edges = boundary_edges(mesh, origin, h);
    let bvh = Bvh::from_vec(tris);
    let values = sign::signed_values(&field, dim, h, &cross, &bvh, &edges);
    Ok(SdfGrid { dim: params.dim, origin, voxel_size: h, values })
}

/// The mesh triangles in voxel coordinates `(p - origin) / h`.
fn voxel_triangles(mesh: &TriMesh, origin: [f64; 3], h: f64) -> Vec<[[f64; 3]; 3]> {
    let inv = 1.0 / h;
    let vox: Vec<[f64; 3]> = mesh
        .vertices
        .iter()
        .map(|v| [(v.x - origin[0]) * inv, (v.y - origin[1]) * inv, (v.z - origin[2]) * inv])
        .collect();
    mesh.faces
        .iter()
        .map(|f| [vox[f[0] as usize], vox[f[1] as usize], vox[f[2] as usize]])
        .collect()
}

/// Edges whose directed uses do not cancel (`#(a->b) != #(b->a)`), in voxel coordinates, after
/// merging vertices at bit-identical positions (texture seams split vertices without opening
/// the surface). Empty exactly when the winding number is an integer away from the surface.
fn boundary_edges(mesh: &TriMesh, origin: [f64; 3], h: f64) -> Vec<[[f64; 3]; 2]> {
    let key = |i: usize| {
        let v = mesh.vertices[i];
        // `+ 0.0` folds -0.0 into 0.0.
        [(v.x + 0.0).to_bits(), (v.y + 0.0).to_bits(), (v.z + 0.0).to_bits()]
    };
    let mut order: Vec<u32> = (0..mesh.vertices.len() as u32).collect();
    order.sort_unstable_by_key(|&i| (key(i as usize), i));
    let mut canon = vec![0u32; mesh.vertices.len()];
    let mut rep = 0u32;
    for (n, &i) in order.iter().enumerate() {
        if n == 0 || key(i as usize) != key(order[n - 1] as usize) {
            rep = i;
        }
        canon[i as usize] = rep;
    }
    let mut edges: Vec<(u32, u32, i32)> = Vec::with_capacity(mesh.faces.len() * 3);
    for f in &mesh.faces {
        for e in 0..3 {
            let (a, b) = (canon[f[e] as usize], canon[f[(e + 1) % 3] as usize]);
            match a.cmp(&b) {
                std::cmp::Ordering::Less => edges.push((a, b, 1)),
                std::cmp::Ordering::Greater => edges.push((b, a, -1)),
                std::cmp::Ordering::Equal => {}
            }
        }
    }
    edges.sort_unstable();
    let inv = 1.0 / h;
    let vox = |i: u32| {
        let v = mesh.vertices[i as usize];
        [(v.x - origin[0]) * inv, (v.y - origin[1]) * inv, (v.z - origin[2]) * inv]
    };
    let mut out = Vec::new();
    let mut n = 0;
    while n < edges.len() {
        let (a, b, _) = edges[n];
        let mut m = 0;
        while n < edges.len() && edges[n].0 == a && edges[n].1 == b {
            m += edges[n].2;
            n += 1;
        }
        if m != 0 {
            out.push([vox(a), vox(b)]);
        }
    }
    out
}

#[cfg(test)]
pub(crate) mod testmesh {
    //! Analytic test shapes: outward-facing triangle meshes with known signed distances.

    use crate::math::{Point3, Vector3};
    use crate::mesh::TriMesh;

    /// An icosphere of `subdivisions` (20 * 4^s faces), radius `r`, centre `c`.
    pub fn icosphere(subdivisions: u32, r: f64, c: [f64; 3]) -> TriMesh {
        let t = (1.0 + 5f64.sqrt()) / 2.0;
        let mut v: Vec<Vector3> = [
            [-1.0, t, 0.0],
            [1.0, t, 0.0],
            [-1.0, -t, 0.0],
            [1.0, -t, 0.0],
            [0.0, -1.0, t],
            [0.0, 1.0, t],
            [0.0, -1.0, -t],
            [0.0, 1.0, -t],
            [t, 0.0, -1.0],
            [t, 0.0, 1.0],
            [-t, 0.0, -1.0],
            [-t, 0.0, 1.0],
        ]
        .iter()
        .map(|p| Vector3::new(p[0], p[1], p[2]).normalize())
        .collect();
        let mut f: Vec<[u32; 3]> = vec![
            [0, 11, 5],
            [0, 5, 1],
            [0, 1, 7],
            [0, 7, 10],
            [0, 10, 11],
            [1, 5, 9],
            [5, 11, 4],
            [11, 10, 2],
            [10, 7, 6],
            [7, 1, 8],
            [3, 9, 4],
            [3, 4, 2],
            [3, 2, 6],
            [3, 6, 8],
            [3, 8, 9],
            [4, 9, 5],
            [2, 4, 11],
            [6, 2, 10],
            [8, 6, 7],
            [9, 8, 1],
        ];
        for _ in 0..subdivisions {
            let mut mids = std::collections::HashMap::new();
            let mut mid = |a: u32, b: u32, v: &mut Vec<Vector3>| {
                *mids.entry((a.min(b), a.max(b))).or_insert_with(|| {
                    v.push(((v[a as usize] + v[b as usize]) * 0.5).normalize());
                    (v.len() - 1) as u32
                })
            };
            let mut nf = Vec::with_capacity(f.len() * 4);
            for [a, b, cc] in f {
                let ab = mid(a, b, &mut v);
                let bc = mid(b, cc, &mut v);
                let ca = mid(cc, a, &mut v);
                nf.extend([[a, ab, ca], [b, bc, ab], [cc, ca, bc], [ab, bc, ca]]);
            }
            f = nf;
        }
        let vertices =
            v.iter().map(|p| Point3::new(c[0] + r * p.x, c[1] + r * p.y, c[2] + r * p.z)).collect();
        TriMesh::new(vertices, f)
    }

    /// An axis-aligned box `[lo, hi]` with each face cut into `n x n` quads (2 triangles each).
    pub fn subdivided_box(lo: [f64; 3], hi: [f64; 3], n: usize) -> TriMesh {
        let mut vertices = Vec::new();
        let mut faces = Vec::new();
        // Each face: a fixed axis and side, two in-plane axes ordered so (u x v) points out.
        for (axis, side) in [(0, 0), (0, 1), (1, 0), (1, 1), (2, 0), (2, 1)] {
            let (mut u, mut w) = ((axis + 1) % 3, (axis + 2) % 3);
            if side == 0 {
                std::mem::swap(&mut u, &mut w);
            }
            let base = vertices.len() as u32;
            for a in 0..=n {
                for b in 0..=n {
                    let mut p = [0.0; 3];
                    p[axis] = if side == 1 { hi[axis] } else { lo[axis] };
                    p[u] = lo[u] + (hi[u] - lo[u]) * a as f64 / n as f64;
                    p[w] = lo[w] + (hi[w] - lo[w]) * b as f64 / n as f64;
                    vertices.push(Point3::new(p[0], p[1], p[2]));
                }
            }
            let id = |a: usize, b: usize| base + (a * (n + 1) + b) as u32;
            for a in 0..n {
                for b in 0..n {
                    faces.push([id(a, b), id(a + 1, b), id(a + 1, b + 1)]);
                    faces.push([id(a, b), id(a + 1, b + 1), id(a, b + 1)]);
                }
            }
        }
        // Faces share positions but not vertex indices along the box edges, like a mesh with
        // seams; the builder treats bit-identical positions as one vertex.
        TriMesh::new(vertices, faces)
    }

    /// A closed cylinder along z: radius `r`, from `z0` to `z1`, `sections` around.
    pub fn cylinder(r: f64, z0: f64, z1: f64, sections: usize) -> TriMesh {
        let mut vertices = vec![Point3::new(0.0, 0.0, z0), Point3::new(0.0, 0.0, z1)];
        for s in 0..sections {
            let a = 2.0 * std::f64::consts::PI * s as f64 / sections as f64;
            vertices.push(Point3::new(r * a.cos(), r * a.sin(), z0));
            vertices.push(Point3::new(r * a.cos(), r * a.sin(), z1));
        }
        let mut faces = Vec::new();
        for s in 0..sections {
            let n = (s + 1) % sections;
            let (b0, t0, b1, t1) =
                (2 + 2 * s as u32, 3 + 2 * s as u32, 2 + 2 * n as u32, 3 + 2 * n as u32);
            faces.push([b0, b1, t1]);
            faces.push([b0, t1, t0]);
            faces.push([0, b1, b0]);
            faces.push([1, t0, t1]);
        }
        TriMesh::new(vertices, faces)
    }

    /// A torus around z: major radius `big`, tube radius `small`.
    pub fn torus(big: f64, small: f64, major: usize, minor: usize) -> TriMesh {
        let mut vertices = Vec::new();
        for a in 0..major {
            let u = 2.0 * std::f64::consts::PI * a as f64 / major as f64;
            for b in 0..minor {
                let v = 2.0 * std::f64::consts::PI * b as f64 / minor as f64;
                let rr = big + small * v.cos();
                vertices.push(Point3::new(rr * u.cos(), rr * u.sin(), small * v.sin()));
            }
        }
        let id = |a: usize, b: usize| ((a % major) * minor + (b % minor)) as u32;
        let mut faces = Vec::new();
        for a in 0..major {
            for b in 0..minor {
                faces.push([id(a, b), id(a + 1, b), id(a + 1, b + 1)]);
                faces.push([id(a, b), id(a + 1, b + 1), id(a, b + 1)]);
            }
        }
        TriMesh::new(vertices, faces)
    }
}

#[cfg(test)]
mod tests {
    use super::testmesh::*;
    use super::*;

    fn params(dim: u32) -> SdfParams {
        SdfParams { dim, padding: 5 }
    }

    /// Compares `grid` with the brute-force reference: (max error within 3 voxels of the
    /// surface, max error elsewhere, fraction of sign disagreements beyond 1 voxel), all in voxels.
    fn compare(grid: &SdfGrid, refg: &SdfGrid) -> (f64, f64, f64) {
        let h = grid.voxel_size;
        let (mut near, mut far, mut bad, mut n) = (0.0f64, 0.0f64, 0usize, 0usize);
        for (a, b) in grid.values.iter().zip(&refg.values) {
            let (a, b) = (*a as f64 / h, *b as f64 / h);
            let err = (a.abs() - b.abs()).abs();
            if b.abs() <= 3.0 {
                near = near.max(err);
            } else {
                far = far.max(err);
            }
            if b.abs() > 1.0 {
                n += 1;
                if a.signum() != b.signum() {
                    bad += 1;
                }
            }
        }
        (near, far, bad as f64 / n.max(1) as f64)
    }

    /// Largest |grid - exact| in voxels, within 3 voxels of the surface and beyond.
    fn analytic_errors(g: &SdfGrid, exact: impl Fn(&Point3) -> f64) -> (f64, f64) {
        let d = g.dim as usize;
        let h = g.voxel_size;
        let (mut near, mut far) = (0.0f64, 0.0f64);
        for i in 0..d {
            for j in 0..d {
                for k in 0..d {
                    let e = exact(&g.point(i, j, k));
                    let err = (g.at(i, j, k) as f64 - e).abs() / h;
                    if e.abs() <= 3.0 * h {
                        near = near.max(err);
                    } else {
                        far = far.max(err);
                    }
                }
            }
        }
        (near, far)
    }

    fn check_against_reference(mesh: &TriMesh, dim: u32) -> (f64, f64, f64) {
        let g = compute(mesh, &params(dim)).unwrap();
        let r = reference::reference_grid(mesh, &params(dim)).unwrap();
        assert_eq!((g.dim, g.origin, g.voxel_size), (r.dim, r.origin, r.voxel_size));
        let (near, far, bad) = compare(&g, &r);
        assert!(near < 0.01, "near-surface error {near} voxels");
        assert!(far < 0.5, "far error {far} voxels");
        assert_eq!(bad, 0.0, "sign disagreements beyond 1 voxel");
        (near, far, bad)
    }

    /// A mesh whose grid would need distances past f32's range (a found fuzz crash: a nearly
    /// flat mesh rescaled to 1e65 m gave a grid of infinities) is refused, not gridded.
    #[test]
    fn extents_beyond_f32_are_refused() {
        for s in [1e38, 1e-39, 1e300, f64::MAX] {
            let m = icosphere(1, s, [0.0; 3]);
            let err = compute(&m, &SdfParams { dim: 12, padding: 2 }).unwrap_err();
            assert!(matches!(err, SdfError::ExtentOutOfRange(_)), "{s}: {err}");
        }
        let g = compute(&icosphere(1, 1e30, [0.0; 3]), &SdfParams { dim: 12, padding: 2 }).unwrap();
        assert!(g.values.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn sphere_matches_reference_and_analytic() {
        let m = icosphere(3, 0.05, [0.01, -0.02, 0.003]);
        check_against_reference(&m, 32);
        // Closed form |p - c| - r, within the tessellation error.
        let g = compute(&m, &params(40)).unwrap();
        let c = Point3::new(0.01, -0.02, 0.003);
        let (near, far) = analytic_errors(&g, |p| (p - c).norm() - 0.05);
        // Deepest point of the tessellation below the sphere, in voxels.
        let tess = (0.05 - reference::distance(&m, &c)) / g.voxel_size;
        assert!(near < tess + 0.01, "near-surface error {near} voxels");
        assert!(far < tess + 0.5, "far error {far} voxels");
    }

    #[test]
    fn box_matches_reference_and_analytic() {
        let (lo, hi) = ([-0.05, -0.03, -0.02], [0.05, 0.03, 0.02]);
        let m = subdivided_box(lo, hi, 3);
        check_against_reference(&m, 28);
        let g = compute(&m, &params(36)).unwrap();
        let (near, far) = analytic_errors(&g, |p| {
            let q: [f64; 3] = [0, 1, 2].map(|a| (lo[a] - p[a]).max(p[a] - hi[a]));
            let outside = (0..3).map(|a| q[a].max(0.0).powi(2)).sum::<f64>().sqrt();
            outside + q[0].max(q[1]).max(q[2]).min(0.0)
        });
        // A box is exact up to rounding; its far field barely deviates either.
        assert!(near < 1e-4, "near-surface error {near} voxels");
        assert!(far < 0.1, "far error {far} voxels");
    }

    #[test]
    fn cylinder_and_torus_match_reference() {
        check_against_reference(&cylinder(0.03, -0.04, 0.05, 48), 30);
        check_against_reference(&torus(0.035, 0.012, 48, 24), 30);
    }

    #[test]
    fn torus_analytic() {
        let (big, small) = (0.035, 0.012);
        let m = torus(big, small, 96, 48);
        let g = compute(&m, &params(48)).unwrap();
        let (near, far) = analytic_errors(&g, |p| (p.x.hypot(p.y) - big).hypot(p.z) - small);
        // Tessellation: flat facets sink up to about r (1 - cos(pi / n)) into each circle.
        let tess = (big * (1.0 - (std::f64::consts::PI / 96.0).cos())
            + small * (1.0 - (std::f64::consts::PI / 48.0).cos()))
            / g.voxel_size;
        assert!(near < tess + 0.01, "near-surface error {near} voxels (tessellation {tess})");
        assert!(far < tess + 0.5, "far error {far} voxels");
    }

    /// Signs against the brute-force winding number, over voxels farther than 1 voxel.
    fn sign_agreement(mesh: &TriMesh, dim: u32) -> f64 {
        let g = compute(mesh, &params(dim)).unwrap();
        let r = reference::reference_grid(mesh, &params(dim)).unwrap();
        let h = g.voxel_size;
        let (mut n, mut ok) = (0usize, 0usize);
        for (a, b) in g.values.iter().zip(&r.values) {
            if (*b as f64).abs() > h {
                n += 1;
                ok += usize::from(a.signum() == b.signum());
            }
        }
        ok as f64 / n as f64
    }

    #[test]
    fn sign_robust_to_holes_flips_and_duplicates() {
        let base = icosphere(3, 0.05, [0.0; 3]);
        let n = base.faces.len();
        // Holes: drop a few scattered faces.
        let mut holes = base.clone();
        holes.faces =
            base.faces.iter().enumerate().filter(|(f, _)| f % 97 != 5).map(|(_, f)| *f).collect();
        // Flips: reverse a few faces.
        let mut flips = base.clone();
        for f in (0..n).step_by(61) {
            flips.faces[f].swap(1, 2);
        }
        // Duplicates: repeat a few faces.
        let mut dups = base.clone();
        for f in (0..n).step_by(37) {
            dups.faces.push(base.faces[f]);
        }
        for (name, m) in [("holes", &holes), ("flips", &flips), ("dups", &dups)] {
            let a = sign_agreement(m, 32);
            assert!(a >= 0.999, "{name}: sign agreement {a}");
        }
    }

    #[test]
    fn big_hole_keeps_signs_of_winding_number() {
        // A sphere missing a whole cap (w drops smoothly through the opening).
        let base = icosphere(3, 0.05, [0.0; 3]);
        let mut m = base.clone();
        m.faces.retain(|f| {
            let c = (0..3).map(|k| base.vertices[f[k] as usize].z).sum::<f64>() / 3.0;
            c > -0.035
        });
        let a = sign_agreement(&m, 32);
        assert!(a >= 0.999, "sign agreement {a}");
    }

    #[test]
    fn deterministic_across_thread_counts() {
        let m = torus(0.035, 0.012, 64, 32);
        let run = |t: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(t).build().unwrap();
            pool.install(|| compute(&m, &params(40)).unwrap())
        };
        let (a, b) = (run(1), run(2));
        assert!(a.values.iter().zip(&b.values).all(|(x, y)| x.to_bits() == y.to_bits()));
        let mut open = m.clone();
        open.faces.truncate(open.faces.len() - 40);
        let pool1 = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let pool2 = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let a = pool1.install(|| compute(&open, &params(36)).unwrap());
        let b = pool2.install(|| compute(&open, &params(36)).unwrap());
        assert!(a.values.iter().zip(&b.values).all(|(x, y)| x.to_bits() == y.to_bits()));
    }

    #[test]
    fn grid_convention_matches_peers() {
        let m = subdivided_box([0.0, 0.0, 0.0], [0.1, 0.06, 0.04], 1);
        let g = compute(&m, &params(100)).unwrap();
        let h = 0.1 / 89.0;
        assert!((g.voxel_size - h).abs() < 1e-15);
        for (a, c) in [0.05, 0.03, 0.02].iter().enumerate() {
            assert!((g.origin[a] - (c - h * 99.0 / 2.0)).abs() < 1e-15);
        }
        assert_eq!(g.values.len(), 100 * 100 * 100);
        // Cell (5, k, l) lies on the face x = 0: value ~0.
        assert!(g.at(5, 50, 50).abs() < 1e-6);
        assert!(g.at(0, 0, 0) > 0.0 && g.at(50, 50, 50) < 0.0);
    }

    #[test]
    fn errors() {
        let m = icosphere(1, 0.05, [0.0; 3]);
        assert_eq!(compute(&TriMesh::default(), &params(32)), Err(SdfError::EmptyMesh));
        assert_eq!(
            compute(&m, &SdfParams { dim: 11, padding: 5 }),
            Err(SdfError::DimTooSmall { dim: 11, padding: 5, min: 12 })
        );
        assert!(matches!(compute(&m, &params(5000)), Err(SdfError::DimTooLarge { .. })));
        let point = TriMesh::new(vec![Point3::origin(); 3], vec![[0, 1, 2]]);
        assert_eq!(compute(&point, &params(32)), Err(SdfError::DegenerateBounds));
        let mut bad = m.clone();
        bad.faces.push([0, 1, 9999]);
        assert!(matches!(
            compute(&bad, &params(32)),
            Err(SdfError::BadFaceIndex { vertex: 9999, .. })
        ));
        let mut nan = m.clone();
        nan.vertices[3].x = f64::NAN;
        assert_eq!(compute(&nan, &params(32)), Err(SdfError::NonFiniteVertex { index: 3 }));
        assert!(SdfError::EmptyMesh.to_string().starts_with("mesh has no faces"));
    }

    #[test]
    fn flat_and_tiny_meshes_do_not_panic() {
        // A single triangle (open, flat): distances exact, w never above 0.5 off the plane.
        let tri = TriMesh::new(
            vec![
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(0.1, 0.0, 0.0),
                Point3::new(0.0, 0.1, 0.0),
            ],
            vec![[0, 1, 2]],
        );
        let g = compute(&tri, &params(24)).unwrap();
        assert!(g.values.iter().all(|v| v.is_finite()));
        let r = reference::reference_grid(&tri, &params(24)).unwrap();
        let (near, far, _) = compare(&g, &r);
        assert!(near < 0.01 && far < 0.5, "{near} {far}");
        // Degenerate faces mixed in.
        let mut m = icosphere(2, 0.05, [0.0; 3]);
        m.faces.push([0, 0, 1]);
        m.faces.push([2, 2, 2]);
        let g = compute(&m, &params(24)).unwrap();
        assert!(g.values.iter().all(|v| v.is_finite()));
    }
}

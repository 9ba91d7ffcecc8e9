//! Triangle meshes: the `TriMesh` type every stage reads, its statistics, and the canonical-frame
//! preprocessing of DESIGN 2.1. File parsers live in [`import`].

pub mod import;
pub mod preprocess;

use crate::math::{Point3, Real, Vector3};

/// An indexed triangle mesh. Indices are validated at construction by the importers, so every
/// face refers to an existing vertex; coordinates are finite.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriMesh {
    pub vertices: Vec<Point3>,
    pub faces: Vec<[u32; 3]>,
}

/// Axis-aligned bounding box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    pub min: Point3,
    pub max: Point3,
}

impl Aabb {
    pub fn extent(&self) -> Vector3 {
        self.max - self.min
    }
    pub fn center(&self) -> Point3 {
        nalgebra::center(&self.min, &self.max)
    }
}

impl TriMesh {
    pub fn new(vertices: Vec<Point3>, faces: Vec<[u32; 3]>) -> Self {
        TriMesh { vertices, faces }
    }

    /// The three corners of face `f`.
    #[inline]
    pub fn triangle(&self, f: usize) -> [Point3; 3] {
        let [a, b, c] = self.faces[f];
        [self.vertices[a as usize], self.vertices[b as usize], self.vertices[c as usize]]
    }

    /// Bounding box of the vertices, `None` for a mesh without vertices.
    pub fn aabb(&self) -> Option<Aabb> {
        let first = *self.vertices.first()?;
        let mut min = first;
        let mut max = first;
        for v in &self.vertices {
            min = min.inf(v);
            max = max.sup(v);
        }
        Some(Aabb { min, max })
    }

    /// Total surface area.
    pub fn area(&self) -> Real {
        (0..self.faces.len())
            .map(|f| {
                let [a, b, c] = self.triangle(f);
                0.5 * (b - a).cross(&(c - a)).norm()
            })
            .sum()
    }

    /// Signed volume by the divergence theorem; meaningful only for closed, consistently oriented
    /// meshes (positive when faces wind counter-clockwise seen from outside).
    pub fn signed_volume(&self) -> Real {
        (0..self.faces.len())
            .map(|f| {
                let [a, b, c] = self.triangle(f);
                a.coords.dot(&b.coords.cross(&c.coords)) / 6.0
            })
            .sum()
    }

    /// True when every edge is shared by exactly two faces that traverse it in opposite
    /// directions: a closed, consistently oriented, edge-manifold surface. Vertices must already
    /// be merged (see [`preprocess::clean`]), since seams duplicate positions.
    pub fn is_watertight(&self) -> bool {
        if self.faces.is_empty() {
            return false;
        }
        // Each directed edge a->b as the undirected key (min, max) with the direction in the low
        // bit; after one sort, every undirected edge must appear exactly twice, once each way.
        let mut edges: Vec<u64> = Vec::with_capacity(self.faces.len() * 3);
        for f in &self.faces {
            for k in 0..3 {
                let (a, b) = (f[k] as u64, f[(k + 1) % 3] as u64);
                let (lo, hi, dir) = if a < b { (a, b, 0) } else { (b, a, 1) };
                edges.push((lo << 33) | (hi << 1) | dir);
            }
        }
        edges.sort_unstable();
        edges.len().is_multiple_of(2)
            && edges
                .chunks_exact(2)
                .all(|p| p[0] >> 1 == p[1] >> 1 && p[0] & 1 == 0 && p[1] & 1 == 1)
    }
}

//! Canonical-frame preprocessing (DESIGN 2.1): clean the mesh, centre it on its bounding box,
//! rotate it into the PCA frame of its vertices, orient it, and rescale synthetic meshes to the
//! gripper. Pure functions of the input mesh, so the same file always gives the same object.

use rustc_hash::FxHashMap;

use crate::math::{GRIPPER_WIDTH, Matrix3, Matrix4, Point3, Real, SYNTHETIC_FIT, Vector3};
use crate::mesh::{Aabb, TriMesh};

/// Why a mesh cannot be brought into the canonical frame.
#[derive(Debug, thiserror::Error, PartialEq)]
#[non_exhaustive]
pub enum PreprocessError {
    #[error("the mesh has no faces")]
    NoFaces,
    #[error("all {0} faces are degenerate (zero area or repeated vertices)")]
    AllDegenerate(usize),
    /// Finite coordinates whose spread overflows on the way to the canonical frame (values near
    /// 1e300, or a nearly flat mesh whose rescale is astronomically large).
    #[error(
        "the coordinates span too wide a range for the canonical frame ({0}); check the mesh's units"
    )]
    OutOfRange(&'static str),
}

/// What cleaning removed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CleanStats {
    pub degenerate_faces: usize,
    pub merged_vertices: usize,
    pub unreferenced_vertices: usize,
}

/// Merges vertices with identical positions (scans duplicate them along texture seams), drops
/// faces that repeat a vertex or have zero area, and drops vertices no face uses. New vertex
/// indices follow first use by the faces, so the result depends only on the input.
pub fn clean(mesh: &TriMesh) -> Result<(TriMesh, CleanStats), PreprocessError> {
    if mesh.faces.is_empty() {
        return Err(PreprocessError::NoFaces);
    }
    // Merge identical positions; -0.0 and 0.0 are the same position.
    let key = |p: &Point3| [p.x + 0.0, p.y + 0.0, p.z + 0.0].map(f64::to_bits);
    let mut first_of: FxHashMap<[u64; 3], u32> = FxHashMap::default();
    first_of.reserve(mesh.vertices.len());
    let mut canon: Vec<u32> = Vec::with_capacity(mesh.vertices.len());
    for (i, p) in mesh.vertices.iter().enumerate() {
        canon.push(*first_of.entry(key(p)).or_insert(i as u32));
    }
    let distinct = first_of.len();
    let diag = mesh.aabb().map(|b| b.extent().norm()).unwrap_or(0.0);
    let min_double_area = crate::math::DEGENERATE_REL_AREA * diag * diag;

    let mut new_index: Vec<u32> = vec![u32::MAX; mesh.vertices.len()];
    let mut vertices = Vec::new();
    let mut faces = Vec::with_capacity(mesh.faces.len());
    let mut degenerate = 0;
    for f in &mesh.faces {
        let c = f.map(|i| canon[i as usize]);
        if c[0] == c[1] || c[1] == c[2] || c[0] == c[2] {
            degenerate += 1;
            continue;
        }
        let [a, b, d] = c.map(|i| mesh.vertices[i as usize]);
        // An area that overflowed to NaN counts as degenerate too.
        let double_area = (b - a).cross(&(d - a)).norm();
        if double_area.is_nan() || double_area <= min_double_area {
            degenerate += 1;
            continue;
        }
        faces.push(c.map(|i| {
            let slot = &mut new_index[i as usize];
            if *slot == u32::MAX {
                *slot = vertices.len() as u32;
                vertices.push(mesh.vertices[i as usize]);
            }
            *slot
        }));
    }
    if faces.is_empty() {
        return Err(PreprocessError::AllDegenerate(mesh.faces.len()));
    }
    let stats = CleanStats {
        degenerate_faces: degenerate,
        merged_vertices: mesh.vertices.len() - distinct,
        unreferenced_vertices: distinct - vertices.len(),
    };
    Ok((TriMesh::new(vertices, faces), stats))
}

/// A mesh in its canonical frame, with the transform that put it there.
#[derive(Clone, Debug)]
pub struct Canonical {
    pub mesh: TriMesh,
    /// `p_obj = obj_from_file * p_file` in homogeneous coordinates (a similarity transform).
    pub obj_from_file: Matrix4,
    /// The uniform scale inside `obj_from_file`.
    pub scale: Real,
    pub clean: CleanStats,
    pub flipped_orientation: bool,
    pub watertight: bool,
    pub bbox: Aabb,
    pub area: Real,
    pub volume: Option<Real>,
}

/// Runs the whole of DESIGN 2.1 on a parsed mesh. `scanned` meshes keep their (metric) scale;
/// others are scaled so the smallest bounding-box side is [`SYNTHETIC_FIT`] times the gripper
/// width.
pub fn canonicalize(mesh: &TriMesh, scanned: bool) -> Result<Canonical, PreprocessError> {
    // Cleaning measures areas against the squared diagonal, which must not overflow.
    if mesh.aabb().is_some_and(|b| !(b.extent().norm_squared()).is_finite()) {
        return Err(PreprocessError::OutOfRange("their extent overflows"));
    }
    let (mut mesh, clean_stats) = clean(mesh)?;
    // Cleaning keeps only faces of positive area, so the box spans at least a plane.
    let bbox = mesh.aabb().ok_or(PreprocessError::NoFaces)?;

    // Centre on the bounding box, then rotate into the PCA frame (x along the largest spread).
    let c0 = bbox.center().coords;
    let rot = pca_rotation(&mesh.vertices, &c0)
        .ok_or(PreprocessError::OutOfRange("their covariance overflows"))?;
    let mut moved: Vec<Point3> =
        mesh.vertices.iter().map(|p| Point3::from(rot * (p.coords - c0))).collect();
    // Resolve the sign ambiguity of the eigenvectors: +z toward the half-space with more vertices,
    // then +x likewise. Each fix is a half-turn, so the frame stays right-handed.
    let mut rot = rot;
    let flip = |rot: &mut Matrix3, moved: &mut Vec<Point3>, axis: usize, keep: usize| {
        let (pos, neg) = moved.iter().fold((0usize, 0usize), |(p, n), v| {
            (p + (v[axis] > 0.0) as usize, n + (v[axis] < 0.0) as usize)
        });
        if neg > pos {
            let mut d = Vector3::from_element(-1.0);
            d[keep] = 1.0;
            let half_turn = Matrix3::from_diagonal(&d);
            *rot = half_turn * *rot;
            for v in moved.iter_mut() {
                *v = Point3::from(half_turn * v.coords);
            }
        }
    };
    flip(&mut rot, &mut moved, 2, 0);
    flip(&mut rot, &mut moved, 0, 2);

    // Re-centre on the rotated bounding box, then scale.
    let rotated_box = bbox_of(&moved);
    let c1 = rotated_box.center().coords;
    let extent = rotated_box.extent();
    let scale = if scanned {
        1.0
    } else {
        let min_extent =
            extent.iter().cloned().filter(|&e| e > 0.0).fold(Real::INFINITY, Real::min);
        SYNTHETIC_FIT * GRIPPER_WIDTH / min_extent
    };
    for v in moved.iter_mut() {
        *v = Point3::from((v.coords - c1) * scale);
    }
    mesh.vertices = moved;

    // p_obj = s * (R (p - c0) - c1) = s R p - s (R c0 + c1)
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&(rot * scale));
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&(-(rot * c0 + c1) * scale));

    let watertight = mesh.is_watertight();
    let mut signed = mesh.signed_volume();
    // Faces wound inward make the enclosed volume negative; reverse them so normals point out.
    // For open meshes the sign of the divergence sum still tells the dominant orientation.
    let flipped = signed < 0.0;
    if flipped {
        for f in mesh.faces.iter_mut() {
            f.swap(1, 2);
        }
        signed = -signed;
    }
    let bbox = mesh.aabb().ok_or(PreprocessError::NoFaces)?;
    let area = mesh.area();
    // Everything the record stores must be finite, or reading the object back would fail.
    let finite = |v: &[Real]| v.iter().all(|c| c.is_finite());
    let all_finite = scale.is_finite()
        && scale > 0.0
        && finite(m.as_slice())
        && mesh.vertices.iter().all(|p| finite(p.coords.as_slice()))
        && area.is_finite()
        && signed.is_finite();
    if !all_finite {
        return Err(PreprocessError::OutOfRange("the rescaled mesh is not finite"));
    }
    Ok(Canonical {
        mesh,
        obj_from_file: m,
        scale,
        clean: clean_stats,
        flipped_orientation: flipped,
        watertight,
        bbox,
        area,
        volume: watertight.then_some(signed),
    })
}

fn bbox_of(points: &[Point3]) -> Aabb {
    let mut min = points[0];
    let mut max = points[0];
    for p in points {
        min = min.inf(p);
        max = max.sup(p);
    }
    Aabb { min, max }
}

/// Rows of the returned matrix are the principal axes, largest variance first, forming a
/// right-handed frame; `None` when the covariance overflows.
fn pca_rotation(points: &[Point3], centre: &Vector3) -> Option<Matrix3> {
    let n = points.len() as Real;
    let mean: Vector3 = points.iter().map(|p| p.coords - centre).sum::<Vector3>() / n;
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = p.coords - centre - mean;
        cov += d * d.transpose();
    }
    cov /= n;
    if !cov.iter().all(|c| c.is_finite()) {
        return None;
    }
    let eig = nalgebra::SymmetricEigen::new(cov);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let x: Vector3 = eig.eigenvectors.column(order[0]).into_owned().normalize();
    let y0: Vector3 = eig.eigenvectors.column(order[1]).into_owned();
    // Re-orthogonalise against rounding before completing the frame.
    let y = (y0 - x * x.dot(&y0)).normalize();
    let z = x.cross(&y);
    let rot = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
    rot.iter().all(|c| c.is_finite()).then_some(rot)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// An axis-aligned box mesh with outward faces, sides `a x b x c`, rotated and shifted.
    fn box_mesh(a: Real, b: Real, c: Real, rot: Matrix3, shift: Vector3) -> TriMesh {
        let mut v = Vec::new();
        for i in 0..8 {
            let p = Vector3::new(
                if i & 1 == 0 { -a } else { a } / 2.0,
                if i & 2 == 0 { -b } else { b } / 2.0,
                if i & 4 == 0 { -c } else { c } / 2.0,
            );
            v.push(Point3::from(rot * p + shift));
        }
        let f = vec![
            [0, 2, 1],
            [1, 2, 3],
            [4, 5, 6],
            [5, 7, 6],
            [0, 1, 4],
            [1, 5, 4],
            [2, 6, 3],
            [3, 6, 7],
            [0, 4, 2],
            [2, 4, 6],
            [1, 3, 5],
            [3, 7, 5],
        ];
        TriMesh::new(v, f)
    }

    /// Found by fuzzing: coordinates near 1e256 gave faces whose areas overflowed to NaN, which
    /// cleaning kept, and then NaN vertices; an almost flat mesh rescales past f64. Such meshes
    /// are refused with a clear error.
    #[test]
    fn coordinates_that_overflow_are_refused() {
        let id = Matrix3::identity();
        for (mesh, scanned) in [
            (box_mesh(1e160, 1e160, 1e160, id, Vector3::zeros()), true),
            (box_mesh(1e153, 1e153, 1e153, id, Vector3::zeros()), true),
            (box_mesh(1e100, 1e100, 1e100, id, Vector3::zeros()), true),
            (box_mesh(1.0, 1.0, 1e-300, id, Vector3::zeros()), false),
        ] {
            let err = canonicalize(&mesh, scanned).unwrap_err();
            assert!(matches!(err, PreprocessError::OutOfRange(_)), "{err}");
        }
        canonicalize(&box_mesh(1e60, 1e60, 1e60, id, Vector3::zeros()), true).unwrap();
    }

    #[test]
    fn box_lands_in_canonical_frame_with_its_transform() {
        let rot = *nalgebra::Rotation3::from_euler_angles(0.3, -0.7, 1.1).matrix();
        let mesh = box_mesh(0.3, 0.2, 0.1, rot, Vector3::new(5.0, -2.0, 1.0));
        let can = canonicalize(&mesh, true).unwrap();
        assert!(can.watertight);
        assert_relative_eq!(can.scale, 1.0);
        // Largest extent along x, smallest along z, centred at the origin.
        let e = can.bbox.extent();
        assert_relative_eq!(e.x, 0.3, epsilon = 1e-9);
        assert_relative_eq!(e.y, 0.2, epsilon = 1e-9);
        assert_relative_eq!(e.z, 0.1, epsilon = 1e-9);
        assert_relative_eq!(can.bbox.center().coords.norm(), 0.0, epsilon = 1e-12);
        assert_relative_eq!(can.volume.unwrap(), 0.3 * 0.2 * 0.1, epsilon = 1e-12);
        assert_relative_eq!(can.area, 2.0 * (0.06 + 0.03 + 0.02), epsilon = 1e-12);
        // The stored transform maps every source vertex onto a canonical vertex (cleaning
        // renumbers vertices, so match by position).
        for src in &mesh.vertices {
            let p = Point3::from_homogeneous(can.obj_from_file * src.to_homogeneous()).unwrap();
            let nearest =
                can.mesh.vertices.iter().map(|v| (v - p).norm()).fold(Real::INFINITY, Real::min);
            assert!(nearest < 1e-12, "{p} is {nearest} from the nearest canonical vertex");
        }
        // A proper rotation times the scale.
        let r = can.obj_from_file.fixed_view::<3, 3>(0, 0).into_owned() / can.scale;
        assert_relative_eq!(r.determinant(), 1.0, epsilon = 1e-12);
    }

    #[test]
    fn synthetic_meshes_are_scaled_to_the_gripper() {
        let mesh = box_mesh(30.0, 20.0, 10.0, Matrix3::identity(), Vector3::zeros());
        let can = canonicalize(&mesh, false).unwrap();
        assert_relative_eq!(can.scale, SYNTHETIC_FIT * GRIPPER_WIDTH / 10.0, epsilon = 1e-12);
        assert_relative_eq!(can.bbox.extent().z, SYNTHETIC_FIT * GRIPPER_WIDTH, epsilon = 1e-12);
    }

    #[test]
    fn z_points_toward_the_heavier_side() {
        // A box plus extra vertices on one side (a pyramid cap of small faces on top).
        let mut mesh = box_mesh(0.3, 0.2, 0.1, Matrix3::identity(), Vector3::zeros());
        let base = mesh.vertices.len() as u32;
        for k in 0..20 {
            let t = k as Real / 20.0;
            mesh.vertices.push(Point3::new(-0.1 + 0.2 * t, 0.0, -0.05));
            mesh.vertices.push(Point3::new(-0.1 + 0.2 * t, 0.01, -0.05));
            mesh.vertices.push(Point3::new(-0.1 + 0.2 * t, 0.0, -0.06));
            mesh.faces.push([base + 3 * k, base + 3 * k + 1, base + 3 * k + 2]);
        }
        let can = canonicalize(&mesh, true).unwrap();
        let above = can.mesh.vertices.iter().filter(|v| v.z > 0.0).count();
        let below = can.mesh.vertices.iter().filter(|v| v.z < 0.0).count();
        assert!(above > below, "{above} above, {below} below");
    }

    #[test]
    fn cleaning_merges_seams_and_drops_degenerate_faces() {
        // Two triangles of a square, each with its own copy of the shared edge, plus junk.
        let v = vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(1.0, 1.0, 0.0),
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 1.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
            Point3::new(7.0, 7.0, 7.0), // unused
            Point3::new(2.0, 0.0, 0.0), // collinear with 0 and 1
        ];
        let f = vec![[0, 1, 2], [3, 4, 5], [0, 0, 1], [0, 1, 7]];
        let (m, s) = clean(&TriMesh::new(v, f)).unwrap();
        assert_eq!(m.vertices.len(), 4);
        assert_eq!(m.faces.len(), 2);
        assert_eq!(
            s,
            CleanStats { degenerate_faces: 2, merged_vertices: 2, unreferenced_vertices: 2 }
        );
    }

    #[test]
    fn inward_faces_are_reversed() {
        let mut mesh = box_mesh(0.3, 0.2, 0.1, Matrix3::identity(), Vector3::zeros());
        for f in mesh.faces.iter_mut() {
            f.swap(0, 1);
        }
        let can = canonicalize(&mesh, true).unwrap();
        assert!(can.flipped_orientation);
        assert!(can.mesh.signed_volume() > 0.0);
    }

    #[test]
    fn all_degenerate_is_an_error() {
        let v = vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(2.0, 0.0, 0.0),
        ];
        let err = canonicalize(&TriMesh::new(v, vec![[0, 1, 2], [0, 0, 0]]), false).unwrap_err();
        assert_eq!(err, PreprocessError::AllDegenerate(2));
    }
}

//! `acronym`: one HDF5 file per object in ACRONYM's layout, with the object's mesh beside it, so
//! ACRONYM's `load_grasps`, `load_mesh` and `create_gripper_marker` read and draw it.
//!
//! The export is a folder laid out like ACRONYM's `data/examples`: `<out>/grasps/<key>.h5` and
//! `<out>/meshes/<key>.obj` (the key's `/`-separated parts become folders; the OBJ is the `mesh`
//! format's). Pass `<out>` as ACRONYM's `mesh_root`. Each `.h5` holds `grasps/transforms`
//! (N x 4 x 4 float64, the gripper pose in the mesh frame, which is dexnet's canonical frame, in
//! metres), `grasps/qualities/flex/object_in_gripper` (N, int64: 1 when P_F >= the threshold,
//! [`super::DEFAULT_PF_THRESHOLD`] = 0.5 unless chosen otherwise, 0 below it or when not
//! evaluated; dexnet's label, not a FleX simulation), `object/file` (the mesh's path relative to
//! `<out>`, e.g. `meshes/psb/1298.obj`), `object/scale` (1.0: the mesh is already in metres, so
//! ACRONYM's loader must not rescale it), `object/com` (3, the solid centroid of the mesh, the
//! surface centroid if it is not watertight), `gripper/type` (the database's gripper when the
//! approach stage ran for a real hand, e.g. `panda` or `robotiq-2f85`; else `panda`) and
//! `gripper/configuration` (1, each finger's opening: half that hand's opening, or half the
//! 0.1 m gripper width). Dexnet's
//! own values sit beside them: `grasps/qualities/dexnet/{pf, epsilon}` (N, float64, NaN when
//! missing), `.../{successes, samples}` (N, int64, -1 when missing), `.../pf_threshold`,
//! `grasps/dexnet/{grasp_id, width, contacts}`, `object/dexnet/{key, scale, obj_from_file}`
//! (the source file's frame: `p_obj = obj_from_file p_file`, row-major) and
//! `gripper/dexnet/tcp_offset`. Strings are scalar fixed-length UTF-8 datasets: h5py returns
//! them as `bytes` (ACRONYM's own files read the same way), so decode `object/file` before
//! `os.path.join` with a `str` root.
//!
//! Gripper frame (the Franka panda's, as ACRONYM's `create_gripper_marker` draws it): origin at
//! the hand's base, +z the approach toward the object, fingers at x = ±0.041 closing along x, the
//! fingertip centre (Franka's TCP) at z = [`PANDA_TCP_OFFSET`] = 0.1034 m. Each transform puts
//! gripper +x along dexnet's closing `axis` (the finger on the -x side is jaw 1, which closes
//! along +axis onto contact 0), +z along the approach direction of [`super::approach_direction`]
//! (from the grasp centre toward the line through the object's origin along the axis), y = z × x,
//! and the TCP on the grasp centre: `T = [[x y z c - 0.1034 z], [0 0 0 1]]`, a proper rigid
//! motion.

use std::io::Write;
use std::path::Path;

use super::hdf5::H5File;
use super::obj::write_obj;
use super::{
    ExportError, ExportObject, ExportOptions, approach_direction, key_path, slash_path, unit_axis,
    write_file,
};
use crate::math::{Real, Vector3};
use crate::mesh::TriMesh;

/// Distance from the panda gripper frame's origin (the hand base) to the fingertip centre along
/// its +z, metres (Franka's hand TCP; ACRONYM's marker has its fingers from 0.066 to 0.112).
pub const PANDA_TCP_OFFSET: Real = 0.1034;

/// The 4 x 4 gripper pose (row-major) in the object frame for a grasp with this centre and unit
/// closing axis.
pub fn gripper_pose(center: &Vector3, axis: &Vector3) -> [Real; 16] {
    pose_with(
        center,
        axis,
        &approach_direction(center, axis),
        &Vector3::new(0.0, 0.0, PANDA_TCP_OFFSET),
    )
}

/// The 4 x 4 hand pose (row-major) for a grasp approached along `z` by a hand whose fingertip
/// centre sits at `tcp` in its own frame: `T = [[x y z c - R tcp], [0 0 0 1]]`.
pub fn pose_with(center: &Vector3, axis: &Vector3, z: &Vector3, tcp: &Vector3) -> [Real; 16] {
    let x = *axis;
    let y = z.cross(&x);
    let t = center - (x * tcp.x + y * tcp.y + z * tcp.z);
    [x.x, y.x, z.x, t.x, x.y, y.y, z.y, t.y, x.z, y.z, z.z, t.z, 0.0, 0.0, 0.0, 1.0]
}

/// One grasp's exported pose: the stored best approach and the database's hand when the
/// approach stage ran, the fixed rule and the Franka TCP otherwise.
fn grasp_pose(g: &super::ExportGrasp, axis: &Vector3) -> [Real; 16] {
    let tcp = match g.approach {
        Some(a) if a.real_hand => Vector3::from(a.tcp),
        _ => Vector3::new(0.0, 0.0, PANDA_TCP_OFFSET),
    };
    pose_with(&Vector3::from(g.center), axis, &g.approach_or_rule(axis), &tcp)
}

/// Centre of mass of a uniform solid bounded by `mesh` (divergence theorem) when the mesh is
/// watertight, as trimesh's `center_mass` computes it; otherwise the area-weighted surface
/// centroid (an open surface bounds no solid); the vertex mean, or the origin, when even that
/// is degenerate.
pub fn center_of_mass(mesh: &TriMesh) -> [Real; 3] {
    let mut volume = 0.0;
    let mut moment = Vector3::zeros();
    let mut area = 0.0;
    let mut area_moment = Vector3::zeros();
    for f in 0..mesh.faces.len() {
        let [a, b, c] = mesh.triangle(f);
        let v = a.coords.dot(&b.coords.cross(&c.coords)) / 6.0;
        volume += v;
        moment += (a.coords + b.coords + c.coords) * (v / 4.0);
        let s = 0.5 * (b - a).cross(&(c - a)).norm();
        area += s;
        area_moment += (a.coords + b.coords + c.coords) * (s / 3.0);
    }
    let com = if mesh.is_watertight() && volume.abs() > 0.0 {
        moment / volume
    } else if area > 0.0 {
        area_moment / area
    } else if !mesh.vertices.is_empty() {
        mesh.vertices.iter().fold(Vector3::zeros(), |s, p| s + p.coords)
            / mesh.vertices.len() as Real
    } else {
        Vector3::zeros()
    };
    com.into()
}

/// Writes one object's ACRONYM `.h5` to `w`; `mesh_file` is what `object/file` names.
pub fn write_acronym_h5(
    object: &ExportObject,
    mesh_file: &str,
    opts: &ExportOptions,
    w: &mut impl Write,
) -> Result<(), ExportError> {
    let n = object.grasps.len();
    let mut transforms = Vec::with_capacity(16 * n);
    for g in &object.grasps {
        let axis = unit_axis(&object.key, g)?;
        transforms.extend_from_slice(&grasp_pose(g, &axis));
    }
    // A grasp without a collision-free approach is no success, whatever its P_F.
    let success: Vec<i64> = object
        .grasps
        .iter()
        .map(|g| (g.reachable() && g.label_pf().is_some_and(|p| p >= opts.pf_threshold)) as i64)
        .collect();
    let mut f = H5File::new();
    f.f64("grasps/transforms", &[n, 4, 4], &transforms);
    f.i64("grasps/qualities/flex/object_in_gripper", &[n], &success);
    let q = |get: &dyn Fn(&super::ExportGrasp) -> Option<f64>| {
        object.grasps.iter().map(|g| get(g).unwrap_or(f64::NAN)).collect::<Vec<_>>()
    };
    let c = |get: &dyn Fn(&super::ExportGrasp) -> Option<u32>| {
        object.grasps.iter().map(|g| get(g).map_or(-1, i64::from)).collect::<Vec<_>>()
    };
    f.f64("grasps/qualities/dexnet/pf", &[n], &q(&|g| g.pf));
    f.f64("grasps/qualities/dexnet/epsilon", &[n], &q(&|g| g.epsilon));
    f.i64("grasps/qualities/dexnet/successes", &[n], &c(&|g| g.successes));
    f.i64("grasps/qualities/dexnet/samples", &[n], &c(&|g| g.samples));
    f.scalar_f64("grasps/qualities/dexnet/pf_threshold", opts.pf_threshold);
    f.i64(
        "grasps/dexnet/grasp_id",
        &[n],
        &object.grasps.iter().map(|g| g.id as i64).collect::<Vec<_>>(),
    );
    f.f64("grasps/dexnet/width", &[n], &object.grasps.iter().map(|g| g.width).collect::<Vec<_>>());
    f.f64(
        "grasps/dexnet/contacts",
        &[n, 2, 3],
        &object.grasps.iter().flat_map(|g| g.contacts.into_iter().flatten()).collect::<Vec<_>>(),
    );
    f.string("object/file", mesh_file);
    f.scalar_f64("object/scale", 1.0);
    f.f64("object/com", &[3], &center_of_mass(&object.mesh));
    f.string("object/dexnet/key", &object.key);
    f.scalar_f64("object/dexnet/scale", object.scale);
    f.f64("object/dexnet/obj_from_file", &[4, 4], &object.obj_from_file);
    // The database's real hand when its approaches were exported; else the Franka panda, the
    // frame the fixed-rule poses are written in.
    let (kind, opening, tcp) = match &object.gripper {
        Some(h) => (h.name.as_str(), h.opening, h.tcp[2]),
        None => ("panda", opts.gripper_width, PANDA_TCP_OFFSET),
    };
    f.string("gripper/type", kind);
    f.f64("gripper/configuration", &[1], &[opening / 2.0]);
    f.scalar_f64("gripper/dexnet/tcp_offset", tcp);
    f.write(w)?;
    Ok(())
}

/// Writes `<dir>/grasps/<key>.h5` and `<dir>/meshes/<key>.obj` for each object.
pub fn write_acronym_dir<'a>(
    objects: impl IntoIterator<Item = &'a ExportObject>,
    opts: &ExportOptions,
    dir: &Path,
) -> Result<(), ExportError> {
    for o in objects {
        let mesh_rel = Path::new("meshes").join(key_path(&o.key, "obj")?);
        let h5_rel = Path::new("grasps").join(key_path(&o.key, "h5")?);
        let mut mesh = Vec::new();
        write_obj(o, &mut mesh)?;
        write_file(dir, &mesh_rel, &mesh)?;
        let mut h5 = Vec::new();
        write_acronym_h5(o, &slash_path(&mesh_rel), opts, &mut h5)?;
        write_file(dir, &h5_rel, &h5)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::export::testdata::{self, bits};
    use crate::math::Matrix4;
    use nalgebra::Vector4;

    #[test]
    fn poses_are_rigid_and_put_the_fingertips_on_the_grasp() {
        for o in testdata::objects() {
            for g in &o.grasps {
                let c = Vector3::from(g.center);
                let a = Vector3::from(g.axis);
                let t = Matrix4::from_row_slice(&gripper_pose(&c, &a));
                let r = t.fixed_view::<3, 3>(0, 0).into_owned();
                assert!((r.transpose() * r - crate::math::Matrix3::identity()).norm() < 1e-12);
                assert!((r.determinant() - 1.0).abs() < 1e-12);
                assert_eq!(t.row(3).into_owned(), Vector4::new(0.0, 0.0, 0.0, 1.0).transpose());
                // Closing along gripper x is the grasp axis.
                assert!((r.column(0) - a).norm() < 1e-12);
                // The fingertip centre lands on the grasp centre.
                let tcp = t * Vector4::new(0.0, 0.0, PANDA_TCP_OFFSET, 1.0);
                assert!((tcp.xyz() - c).norm() < 1e-12 * (1.0 + c.norm()));
                // The two finger pads (panda's at x = +-0.041) straddle the contacts on the axis.
                let pad = |s: f64| (t * Vector4::new(s * 0.041, 0.0, PANDA_TCP_OFFSET, 1.0)).xyz();
                assert!(((pad(1.0) - pad(-1.0)) - a * 0.082).norm() < 1e-12 * (1.0 + c.norm()));
            }
        }
    }

    #[test]
    fn center_of_mass_of_shapes() {
        let mut cube = testdata::cube(0.5);
        for v in &mut cube.vertices {
            v.x += 2.0;
        }
        let c = center_of_mass(&cube);
        assert!((c[0] - 2.0).abs() < 1e-12 && c[1].abs() < 1e-12 && c[2].abs() < 1e-12);
        // An open mesh: one triangle.
        let tri = TriMesh::new(
            vec![[0.0, 0.0, 1.0].into(), [3.0, 0.0, 1.0].into(), [0.0, 3.0, 1.0].into()],
            vec![[0, 1, 2]],
        );
        let c = center_of_mass(&tri);
        assert!(
            (c[0] - 1.0).abs() < 1e-12 && (c[1] - 1.0).abs() < 1e-12 && (c[2] - 1.0).abs() < 1e-12
        );
        assert_eq!(center_of_mass(&TriMesh::default()), [0.0; 3]);
    }

    #[test]
    fn deterministic_files() {
        let objects = testdata::objects();
        let one = |o: &ExportObject| {
            let mut v = Vec::new();
            write_acronym_h5(o, "meshes/x.obj", &ExportOptions::default(), &mut v).unwrap();
            v
        };
        assert_eq!(one(&objects[0]), one(&objects[0]));
        let a = tempfile::tempdir().unwrap();
        let b = tempfile::tempdir().unwrap();
        write_acronym_dir(&objects, &ExportOptions::default(), a.path()).unwrap();
        write_acronym_dir(&objects, &ExportOptions::default(), b.path()).unwrap();
        for rel in [
            "grasps/psb/12\"9,8.h5",
            "meshes/psb/12\"9,8.obj",
            "grasps/ycb/box.h5",
            "grasps/flat/empty.h5",
        ] {
            assert_eq!(
                std::fs::read(a.path().join(rel)).unwrap(),
                std::fs::read(b.path().join(rel)).unwrap()
            );
        }
    }

    #[test]
    fn acronym_loaders_read_it() {
        let objects = testdata::objects();
        let opts = ExportOptions { gripper_width: 0.1, pf_threshold: 0.4 };
        let dir = tempfile::tempdir().unwrap();
        write_acronym_dir(&objects, &opts, dir.path()).unwrap();
        let Some(doc) = testdata::check_exports(&["--acronym".as_ref(), dir.path().as_os_str()])
        else {
            return;
        };
        for o in &objects {
            let rel = slash_path(&Path::new("grasps").join(key_path(&o.key, "h5").unwrap()));
            let d = &doc["acronym"][dir.path().to_str().unwrap()][rel.as_str()];
            assert_eq!(
                d["object_file"],
                slash_path(&Path::new("meshes").join(key_path(&o.key, "obj").unwrap())).as_str()
            );
            assert_eq!(bits(&d["object_scale"]), 1.0);
            assert_eq!(d["gripper_type"], "panda");
            assert_eq!(d["key"], o.key.as_str());
            assert_eq!(d["transforms_shape"], serde_json::json!([o.grasps.len(), 4, 4]));
            assert_eq!(d["mesh_vertices"], o.mesh.vertices.len());
            let com: Vec<f64> = d["object_com"].as_array().unwrap().iter().map(bits).collect();
            let want = center_of_mass(&o.mesh);
            assert_eq!(com, want);
            // trimesh's own centre of mass, when trimesh is installed (the meshes are watertight).
            if d["mesh_reader"] == "trimesh" {
                let trimesh_com: Vec<f64> =
                    d["mesh_center_mass"].as_array().unwrap().iter().map(bits).collect();
                for k in 0..3 {
                    assert!((trimesh_com[k] - want[k]).abs() < 1e-12);
                }
            }
            let success: Vec<i64> =
                d["success"].as_array().unwrap().iter().map(|v| v.as_i64().unwrap()).collect();
            assert_eq!(
                success,
                o.grasps.iter().map(|g| g.pf.is_some_and(|p| p >= 0.4) as i64).collect::<Vec<_>>()
            );
            let pf: Vec<f64> = d["pf"].as_array().unwrap().iter().map(bits).collect();
            for (p, g) in pf.iter().zip(&o.grasps) {
                assert!(Some(*p) == g.pf || p.is_nan() && g.pf.is_none());
            }
            for (k, g) in d["grasps"].as_array().unwrap().iter().zip(&o.grasps) {
                assert!(
                    (bits(&k["det"]) - 1.0).abs() < 1e-12 && bits(&k["orthonormal_error"]) < 1e-12
                );
                let v = |name: &str| {
                    Vector3::from_iterator(k[name].as_array().unwrap().iter().map(bits))
                };
                assert!((v("closing") - Vector3::from(g.axis)).norm() < 1e-12);
                let c = Vector3::from(g.center);
                assert!((v("fingertip_center") - c).norm() < 1e-12 * (1.0 + c.norm()));
            }
        }
    }
}

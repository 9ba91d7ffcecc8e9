//! Grasp-table exporters: pure writers that turn [`ExportObject`]s (filled from one store snapshot
//! by the cli) into the files other tools read. One file per format: [`csv`] (pandas),
//! [`npz`] (numpy), [`graspnet`] (GraspNet-1Billion `.npy` grasp arrays), [`acronym`] (ACRONYM's
//! HDF5 layout, through the minimal writer in [`hdf5`]), and [`obj`] (the preprocessed meshes).
//! [`npy`] holds the `.npy` and stored-zip encoders the others share.
//!
//! Every writer is deterministic: the same objects give the same bytes (no timestamps, no hash
//! order, no thread count), which is what makes a release's export reproducible. Writers never
//! print and never read the store; a single-stream writer takes `&mut impl Write`, a per-object
//! format takes a directory, creating it and the folders inside as needed (the cli passes a
//! temporary one and renames it when the export is complete).
//!
//! Frames: everything is in the object's canonical frame (DESIGN 2.1: bounding-box centre at the
//! origin, PCA axes, metres). A grasp's `axis` is the unit closing axis; jaw 1 closes along
//! `+axis` onto contact 0. Formats that need a full gripper pose (ACRONYM, GraspNet) also need an
//! approach direction, which dexnet grasps do not store; [`approach_direction`] derives it the
//! same way for both.

pub mod acronym;
pub mod csv;
pub mod graspnet;
pub mod hdf5;
pub mod npy;
pub mod npz;
pub mod obj;
pub mod source;

use std::io;
use std::path::{Path, PathBuf};

use crate::math::{Real, Vector3};

/// One object as exported: everything in its canonical frame, metres.
pub struct ExportObject {
    pub key: String, // e.g. "psb/1298"
    pub dataset: String,
    pub category: Option<String>,
    pub mesh: crate::mesh::TriMesh, // preprocessed, canonical frame
    pub obj_from_file: [f64; 16],   // row-major similarity: p_obj = M p_file
    pub scale: f64,                 // the uniform scale inside obj_from_file
    pub grasps: Vec<ExportGrasp>,
    pub sdf: Option<ExportSdf>,      // only when the user asked for grids
    pub embedding: Option<Vec<f32>>, // only when present and asked
    /// The real hand the grasps' approaches were searched for (`build --gripper`); `None` for
    /// the ideal jaws or before the approach stage ran.
    pub gripper: Option<ExportGripper>,
}

/// The database's gripper, as the exports name it.
#[derive(Clone, Debug, PartialEq)]
pub struct ExportGripper {
    /// The description's name (`panda`, `robotiq-2f85`, ...).
    pub name: String,
    /// Full opening the fingers approach with, metres.
    pub opening: f64,
    /// The fingertip centre in the hand frame (+z the approach), metres.
    pub tcp: [f64; 3],
}

pub struct ExportGrasp {
    pub id: u32,
    pub center: [f64; 3],
    pub axis: [f64; 3], // unit closing axis; jaw 1 closes along +axis onto contact 0
    pub width: f64,     // distance between the contacts
    pub contacts: [[f64; 3]; 2],
    pub normals: [[f64; 3]; 2], // unit, pointing into the object
    pub pf: Option<f64>,        // None before the quality stage ran
    pub successes: Option<u32>,
    pub samples: Option<u32>,
    pub epsilon: Option<f64>,
    /// The approach stage's result for the database's gripper; `None` before it ran (and in
    /// releases, which do not freeze approaches): the exports then use [`approach_direction`].
    pub approach: Option<ExportApproach>,
}

/// One grasp's approaches, as the exports use them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExportApproach {
    /// The best collision-free approach (unit, object frame); `None` when no angle is free.
    pub direction: Option<[f64; 3]>,
    /// How many of `angles` approach angles are free.
    pub free_angles: u32,
    pub angles: u32,
    /// False when the grasp is wider than the gripper opens.
    pub fits: bool,
    /// A real hand (not the ideal jaws): its `tcp` and hand-aware P_F apply.
    pub real_hand: bool,
    /// The fingertip centre in the hand frame (+z the approach), metres.
    pub tcp: [f64; 3],
    /// The hand-aware P_F (real hands only).
    pub hand_pf: Option<f64>,
}

impl ExportGrasp {
    /// The approach direction the exports write: the stored best one, else the fixed rule.
    pub fn approach_or_rule(&self, axis: &Vector3) -> Vector3 {
        match self.approach.and_then(|a| a.direction) {
            Some(d) => Vector3::from(d),
            None => approach_direction(&Vector3::from(self.center), axis),
        }
    }

    /// False only when the approach stage ran and found no collision-free approach.
    pub fn reachable(&self) -> bool {
        self.approach.is_none_or(|a| a.direction.is_some())
    }

    /// The success probability the exports label with: the hand-aware P_F for a real hand,
    /// P_F otherwise; `None` before the quality stage ran.
    pub fn label_pf(&self) -> Option<f64> {
        match self.approach {
            Some(a) if a.real_hand => a.hand_pf,
            _ => self.pf,
        }
    }
}

pub struct ExportSdf {
    pub dim: u32,
    pub origin: [f64; 3],
    pub voxel_size: f64,
    pub values: Vec<f32>,
} // [i][j][k], k fastest

pub struct ExportOptions {
    pub gripper_width: f64, /* 0.1 */
    pub pf_threshold: f64,  /* success label for ACRONYM */
}

impl Default for ExportOptions {
    /// The dexnet gripper's 0.1 m opening, and P_F >= 0.5 labelled a success: the grasp is more
    /// likely to hold than not under the sampled uncertainty.
    fn default() -> Self {
        ExportOptions {
            gripper_width: crate::math::GRIPPER_WIDTH,
            pf_threshold: DEFAULT_PF_THRESHOLD,
        }
    }
}

/// ACRONYM's binary `object_in_gripper` label is `pf >= DEFAULT_PF_THRESHOLD` unless the user
/// chose another threshold; a grasp without P_F is labelled 0.
pub const DEFAULT_PF_THRESHOLD: Real = 0.5;

/// Below this distance (metres) from the line through the object's origin along the closing axis,
/// a grasp centre gives no radial direction, and [`approach_direction`] falls back to the axis's
/// tangent basis.
pub const RADIAL_EPS: Real = 1e-6;

/// Errors of the exporters. Each names the object so the user can find it.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ExportError {
    #[error("cannot write the export: {0}")]
    Io(#[from] io::Error),
    #[error("cannot write {}: {source}", path.display())]
    IoAt { path: PathBuf, source: io::Error },
    #[error(
        "object key {key:?} cannot name a file ({reason}); export it with a single-file format (csv, npz) instead"
    )]
    BadKey { key: String, reason: &'static str },
    #[error(
        "object {key} has an embedding of {found} values where earlier objects have {expected}; recompute the embeddings with one model"
    )]
    EmbeddingDim { key: String, expected: usize, found: usize },
    #[error(
        "object {key} has an sdf grid of {found} values where its dimension {dim} needs {expected}; rebuild it with `dexnet sdf`"
    )]
    SdfSize { key: String, dim: u32, expected: usize, found: usize },
    #[error(
        "object {key}, grasp {id}: the closing axis has length {norm}, not 1; run `dexnet check` and rebuild the grasps"
    )]
    BadAxis { key: String, id: u32, norm: Real },
}

/// Unit closing axis of a grasp, refusing a zero or non-finite one (the gripper pose formats
/// would otherwise write NaN rotations).
pub(crate) fn unit_axis(key: &str, g: &ExportGrasp) -> Result<Vector3, ExportError> {
    let a = Vector3::from(g.axis);
    let norm = a.norm();
    if !(norm.is_finite() && (norm - 1.0).abs() < 1e-3) {
        return Err(ExportError::BadAxis { key: key.to_owned(), id: g.id, norm });
    }
    Ok(a / norm)
}

/// The approach direction (the way the gripper moves toward the object) for a grasp with centre
/// `center` and unit closing axis `axis`, both in the canonical frame: from the grasp centre
/// toward the line through the object's origin (its bounding-box centre) along the closing axis,
/// i.e. `-(c - (c.a)a) / |c - (c.a)a|`, so the gripper comes in from outside the object, radially.
/// When the centre lies within [`RADIAL_EPS`] of that line there is no radial direction, and the
/// first vector of [`tangent_basis`]`(axis)` is used. Always a unit vector perpendicular to `axis`.
pub fn approach_direction(center: &Vector3, axis: &Vector3) -> Vector3 {
    crate::gripper::approach::preferred_approach(center, axis)
}

/// Relative path for an object's per-object file: the key's `/`-separated parts become folders
/// (`psb/1298` -> `psb/1298.<ext>`), so distinct keys never share a file.
pub fn key_path(key: &str, ext: &str) -> Result<PathBuf, ExportError> {
    let bad = |reason| Err(ExportError::BadKey { key: key.to_owned(), reason });
    let mut path = PathBuf::new();
    for part in key.split('/') {
        if part.is_empty() {
            return bad("an empty path component");
        }
        if part == "." || part == ".." {
            return bad("a `.` or `..` component");
        }
        if part.contains(['\\', '\0']) {
            return bad("a backslash or NUL");
        }
        path.push(part);
    }
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".");
    name.push(ext);
    path.set_file_name(name);
    Ok(path)
}

/// Writes `bytes` to `dir/rel`, creating the folders between.
pub(crate) fn write_file(dir: &Path, rel: &Path, bytes: &[u8]) -> Result<(), ExportError> {
    let path = dir.join(rel);
    let at = |source| ExportError::IoAt { path: path.clone(), source };
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).map_err(at)?;
    }
    std::fs::write(&path, bytes).map_err(at)
}

/// A `/`-separated relative path as text, the same on every platform (it goes into files).
pub(crate) fn slash_path(rel: &Path) -> String {
    let parts: Vec<String> =
        rel.components().map(|c| c.as_os_str().to_string_lossy().into_owned()).collect();
    parts.join("/")
}

#[cfg(test)]
pub(crate) mod testdata {
    //! A small, awkward data set every writer's tests share: a quoted key, a missing category,
    //! grasps with and without quality, a grasp whose centre sits on its own axis line.

    use super::*;
    use crate::math::Point3;
    use crate::mesh::TriMesh;

    pub fn cube(h: f64) -> TriMesh {
        let v = |x: f64, y: f64, z: f64| Point3::new(x * h, y * h, z * h);
        let vertices = vec![
            v(-1., -1., -1.),
            v(1., -1., -1.),
            v(1., 1., -1.),
            v(-1., 1., -1.),
            v(-1., -1., 1.),
            v(1., -1., 1.),
            v(1., 1., 1.),
            v(-1., 1., 1.),
        ];
        let faces = vec![
            [0, 2, 1],
            [0, 3, 2],
            [4, 5, 6],
            [4, 6, 7],
            [0, 1, 5],
            [0, 5, 4],
            [1, 2, 6],
            [1, 6, 5],
            [2, 3, 7],
            [2, 7, 6],
            [3, 0, 4],
            [3, 4, 7],
        ];
        TriMesh::new(vertices, faces)
    }

    fn grasp(id: u32, center: [f64; 3], axis: [f64; 3], half: f64, q: bool) -> ExportGrasp {
        let a = Vector3::from(axis).normalize();
        let c = Vector3::from(center);
        let c0 = c - a * half;
        let c1 = c + a * half;
        ExportGrasp {
            id,
            center,
            axis: a.into(),
            width: 2.0 * half,
            contacts: [c0.into(), c1.into()],
            normals: [a.into(), (-a).into()],
            pf: q.then_some(0.1 + 0.2 * id as f64),
            successes: q.then_some(id * 7),
            samples: q.then_some(50),
            epsilon: q.then_some(1e-7 * (id as f64 + 1.0) / 3.0),
            approach: None,
        }
    }

    pub fn objects() -> Vec<ExportObject> {
        let s = 0.04 / 3.0;
        let mut m = [0.0; 16];
        for i in 0..3 {
            m[i * 5] = s;
        }
        m[3] = 0.001;
        m[15] = 1.0;
        vec![
            ExportObject {
                gripper: None,
                key: "psb/12\"9,8".into(),
                dataset: "psb".into(),
                category: Some("mug, \"big\"\nred".into()),
                mesh: cube(0.04),
                obj_from_file: m,
                scale: s,
                grasps: vec![
                    grasp(0, [0.0, 0.0, 0.0], [1.0, 0.0, 0.0], 0.04, true),
                    grasp(3, [0.01, 0.02, -0.005], [0.0, 0.6, 0.8], 0.03, true),
                    grasp(4, [0.1 + 0.2, -1e-20, 1e21], [0.0, 0.0, -1.0], 0.02, false),
                ],
                sdf: Some(ExportSdf {
                    dim: 3,
                    origin: [-0.05, -0.05, -0.05],
                    voxel_size: 0.05,
                    values: (0..27).map(|i| i as f32 * 0.25 - 3.0).collect(),
                }),
                embedding: Some(vec![0.5, -1.25, 3.0]),
            },
            ExportObject {
                gripper: None,
                key: "ycb/box".into(),
                dataset: "ycb".into(),
                category: None,
                mesh: cube(0.02),
                obj_from_file: {
                    let mut m = [0.0; 16];
                    m[0] = 1.0;
                    m[5] = 1.0;
                    m[10] = 1.0;
                    m[15] = 1.0;
                    m
                },
                scale: 1.0,
                grasps: vec![grasp(1, [0.0, 0.005, 0.0], [0.0, 0.0, 1.0], 0.02, false)],
                sdf: None,
                embedding: None,
            },
            ExportObject {
                gripper: None,
                key: "flat/empty".into(),
                dataset: "flat".into(),
                category: Some("Ünïcode ✓".into()),
                mesh: cube(0.01),
                obj_from_file: [1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1.],
                scale: 1.0,
                grasps: vec![],
                sdf: None,
                embedding: Some(vec![1.0, 2.0, 3.0]),
            },
        ]
    }

    /// [`objects`] with the approach stage's results on the first object (a free best approach,
    /// a grasp too wide for the hand, every angle free) and none on the others.
    pub fn with_approaches() -> Vec<ExportObject> {
        let mut objects = objects();
        let approach = |direction: Option<[f64; 3]>, free_angles, fits| ExportApproach {
            direction,
            free_angles,
            angles: 36,
            fits,
            real_hand: true,
            tcp: [0.0, 0.0, 0.1034],
            hand_pf: Some(0.5),
        };
        let g = &mut objects[0].grasps;
        g[0].approach = Some(approach(Some([0.0, 0.6, -0.8]), 12, true));
        g[1].approach = Some(approach(None, 0, false));
        g[2].approach = Some(approach(Some([-1.0, 0.0, 0.0]), 36, true));
        objects
    }

    /// The Python with numpy, pandas and h5py the reader tests run, if any: `DEXNET_PYTHON`,
    /// the project's `.venv` (made by `tools/setup.sh`), `~/peers/.venv`, then `python3`.
    pub fn python() -> Option<std::path::PathBuf> {
        let mut candidates = Vec::new();
        if let Ok(p) = std::env::var("DEXNET_PYTHON") {
            candidates.push(std::path::PathBuf::from(p));
        }
        candidates.push(Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python"));
        if let Some(home) = std::env::var_os("HOME") {
            candidates.push(std::path::Path::new(&home).join("peers/.venv/bin/python"));
        }
        candidates.push("python3".into());
        candidates.into_iter().find(|p| {
            std::process::Command::new(p)
                .args(["-c", "import numpy, pandas, h5py"])
                .output()
                .is_ok_and(|o| o.status.success())
        })
    }

    /// Runs `tools/check_exports.py --bits` with `args` and parses its JSON document.
    pub fn check_exports(args: &[&std::ffi::OsStr]) -> Option<serde_json::Value> {
        let Some(py) = python() else {
            println!("note: no python3 with numpy, pandas and h5py; reader check skipped");
            return None;
        };
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/check_exports.py");
        let out =
            std::process::Command::new(py).arg(script).arg("--bits").args(args).output().unwrap();
        assert!(
            out.status.success(),
            "check_exports.py failed:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        Some(serde_json::from_slice(&out.stdout).unwrap())
    }

    /// A float that check_exports.py reported as its IEEE-754 bits (`--bits`).
    pub fn bits(v: &serde_json::Value) -> f64 {
        f64::from_bits(v.as_u64().unwrap_or_else(|| panic!("not float bits: {v}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::tangent_basis;

    #[test]
    fn approach_is_unit_perpendicular_and_radial() {
        let a = Vector3::new(0.0, 0.6, 0.8);
        let c = Vector3::new(0.01, 0.02, -0.005);
        let d = approach_direction(&c, &a);
        assert!((d.norm() - 1.0).abs() < 1e-12);
        assert!(d.dot(&a).abs() < 1e-12);
        // Moving along the approach brings the centre closer to the axis line through the origin.
        let radial = |p: Vector3| (p - a * p.dot(&a)).norm();
        assert!(radial(c + d * 1e-3) < radial(c));
        // On the line itself: the tangent basis fallback.
        let d0 = approach_direction(&(a * 0.01), &a);
        assert!((d0 - tangent_basis(&a).0).norm() < 1e-12);
    }

    #[test]
    fn key_paths() {
        assert_eq!(key_path("psb/1298", "h5").unwrap(), Path::new("psb").join("1298.h5"));
        assert_eq!(key_path("a b/c.d", "npy").unwrap(), Path::new("a b").join("c.d.npy"));
        for bad in ["", "a//b", "../x", "a/./b", "a\\b", "/abs"] {
            assert!(matches!(key_path(bad, "h5"), Err(ExportError::BadKey { .. })), "{bad}");
        }
        assert_eq!(slash_path(&key_path("x/y/z", "obj").unwrap()), "x/y/z.obj");
    }
}

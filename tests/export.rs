//! `dexnet export`: every format opened by the reader its users use (pandas, numpy, h5py via
//! tools/check_exports.py), compared with what `dexnet show --json` reports; releases export the
//! same bytes however the dataset changes afterwards.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::Value;

use crate::common::*;

const FAST: &[&str] = &["--grasps", "25", "--samples", "40", "--sdf-dim", "40"];

fn dataset(dir: &Path) -> PathBuf {
    let db = dir.join("d.redb");
    assert!(run_dexnet(&db, &["init"]).status.success());
    let src = dir.join("shapes");
    std::fs::create_dir(&src).unwrap();
    for f in ["box_04x06x10.obj", "mug_r04_h10.obj", "cylinder_r02_h10.off"] {
        std::fs::copy(fixtures().join("meshes").join(f), src.join(f)).unwrap();
    }
    assert!(run_dexnet(&db, &["import", src.to_str().unwrap()]).status.success());
    let mut b = vec!["build"];
    b.extend_from_slice(FAST);
    assert!(run_dexnet(&db, &b).status.success());
    db
}

fn export(db: &Path, format: &str, out: &Path, extra: &[&str]) {
    let mut a = vec!["export", "--format", format, "--out", out.to_str().unwrap()];
    a.extend_from_slice(extra);
    let o = run_dexnet(db, &a);
    assert!(o.status.success(), "export {format}: {}", stderr(&o));
}

fn read_with_python(args: &[String]) -> Value {
    let py = python_with(&["numpy", "pandas", "h5py"]).expect(
        "no python3 with numpy, pandas and h5py: run tools/setup.sh (or set DEXNET_PYTHON)",
    );
    let o = std::process::Command::new(py)
        .arg(root().join("tools/check_exports.py"))
        .args(args)
        .output()
        .unwrap();
    assert!(o.status.success(), "check_exports.py: {}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()))
}

fn vec3(v: &Value) -> [f64; 3] {
    [0, 1, 2].map(|i| v[i].as_f64().unwrap())
}

#[test]
fn every_format_reads_back_in_its_users_reader() {
    let dir = tempfile::tempdir().unwrap();
    let db = dataset(dir.path());
    let out = dir.path().join("out");
    std::fs::create_dir(&out).unwrap();
    let (csv, npz, acr, gn, mesh) = (
        out.join("g.csv"),
        out.join("g.npz"),
        out.join("acronym"),
        out.join("graspnet"),
        out.join("meshes"),
    );
    export(&db, "csv", &csv, &[]);
    export(&db, "npz", &npz, &["--sdf"]);
    export(&db, "acronym", &acr, &[]);
    export(&db, "graspnet", &gn, &[]);
    export(&db, "mesh", &mesh, &[]);
    // Nothing half-written is left beside the outputs.
    let names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.contains("partial")), "{names:?}");
    // An existing output is refused without --force.
    let o = run_dexnet(&db, &["export", "--format", "csv", "--out", csv.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("--force"));

    let s = |p: &Path| p.to_str().unwrap().to_string();
    let doc = read_with_python(&[
        "--csv".into(),
        s(&csv),
        "--npz".into(),
        s(&npz),
        "--acronym".into(),
        s(&acr),
        "--graspnet".into(),
        s(&gn),
        "--mesh".into(),
        s(&mesh),
    ]);

    // What dexnet itself reports, per object and grasp id.
    let ls = json(&run_dexnet(&db, &["ls", "--json"]));
    let mut truth: BTreeMap<(String, u64), Value> = BTreeMap::new();
    let mut keys = Vec::new();
    for o in ls["objects"].as_array().unwrap() {
        let key = o["key"].as_str().unwrap().to_string();
        let show = json(&run_dexnet(&db, &["show", &key, "--json", "--top", "1000"]));
        for g in show["grasps"].as_array().unwrap() {
            truth.insert((key.clone(), g["id"].as_u64().unwrap()), g.clone());
        }
        keys.push(key);
    }
    assert_eq!(keys.len(), 3);

    // csv through pandas: dtypes and every value.
    let c = &doc["csv"][s(&csv)];
    assert_eq!(c["dtypes"]["grasp_id"], "int64");
    assert_eq!(c["dtypes"]["pf"], "float64");
    assert_eq!(c["dtypes"]["successes"], "int64");
    let rows = c["rows"].as_array().unwrap();
    assert_eq!(rows.len(), truth.len());
    for r in rows {
        let t = &truth[&(r["key"].as_str().unwrap().to_string(), r["grasp_id"].as_u64().unwrap())];
        for (i, axis) in ["x", "y", "z"].iter().enumerate() {
            assert!(close(
                r[format!("center_{axis}")].as_f64().unwrap(),
                t["center"][i].as_f64().unwrap()
            ));
            assert!(close(
                r[format!("axis_{axis}")].as_f64().unwrap(),
                t["axis"][i].as_f64().unwrap()
            ));
        }
        assert!(close(r["width"].as_f64().unwrap(), t["width"].as_f64().unwrap()));
        assert!(close(r["pf"].as_f64().unwrap(), t["pf"].as_f64().unwrap()));
        assert!(close(r["epsilon"].as_f64().unwrap(), t["epsilon"].as_f64().unwrap()));
        assert_eq!(r["samples"], 40);
    }

    // npz through numpy.
    let n = &doc["npz"][s(&npz)];
    assert_eq!(n["center"]["shape"], serde_json::json!([truth.len(), 3]));
    assert_eq!(n["keys"]["data"].as_array().unwrap().len(), 3);
    assert_eq!(n["sdf_0"]["shape"], serde_json::json!([40, 40, 40]));
    assert_eq!(n["sdf_0"]["dtype"], "float32");
    let ids = n["grasp_id"]["data"].as_array().unwrap();
    let objs = n["object_index"]["data"].as_array().unwrap();
    let pf = n["pf"]["data"].as_array().unwrap();
    for ((id, oi), p) in ids.iter().zip(objs).zip(pf) {
        let key = n["keys"]["data"][oi.as_u64().unwrap() as usize].as_str().unwrap().to_string();
        assert!(close(
            p.as_f64().unwrap(),
            truth[&(key, id.as_u64().unwrap())]["pf"].as_f64().unwrap()
        ));
    }

    // ACRONYM through h5py, as acronym_tools loads it: proper rigid transforms whose closing axis
    // and fingertip centre are the stored grasp's.
    let a = doc["acronym"][s(&acr)].as_object().unwrap();
    assert_eq!(a.len(), 3, "{:?}", a.keys());
    for (_, f) in a {
        let key = f["key"].as_str().unwrap().to_string();
        assert_eq!(f["gripper_type"], "panda");
        assert_eq!(f["object_scale"], 1.0);
        let grasps = f["grasps"].as_array().unwrap();
        let pfs = f["pf"].as_array().unwrap();
        let success = f["success"].as_array().unwrap();
        assert_eq!(grasps.len(), truth.range((key.clone(), 0)..(key.clone(), u64::MAX)).count());
        for (i, g) in grasps.iter().enumerate() {
            let t = &truth[&(key.clone(), i as u64)];
            assert!(
                (g["det"].as_f64().unwrap() - 1.0).abs() < 1e-9
                    && g["orthonormal_error"].as_f64().unwrap() < 1e-9,
                "{g}"
            );
            let (closing, axis) = (vec3(&g["closing"]), vec3(&t["axis"]));
            assert!((0..3).all(|k| (closing[k] - axis[k]).abs() < 1e-9), "{g} vs {t}");
            let (tip, center) = (vec3(&g["fingertip_center"]), vec3(&t["center"]));
            assert!((0..3).all(|k| (tip[k] - center[k]).abs() < 1e-9), "{g} vs {t}");
            assert!(close(pfs[i].as_f64().unwrap(), t["pf"].as_f64().unwrap()));
            assert_eq!(success[i].as_i64().unwrap(), (t["pf"].as_f64().unwrap() >= 0.5) as i64);
        }
        assert!(f["mesh_faces"].as_u64().unwrap() > 100);
    }

    // GraspNet rows: score is P_F, the rotation's y column the closing axis, the translation the centre.
    let g = &doc["graspnet"][s(&gn)];
    for entry in g["index"].as_array().unwrap() {
        let key = entry["key"].as_str().unwrap().to_string();
        let arr = &g["arrays"][entry["file"].as_str().unwrap()];
        assert_eq!(arr["shape"][1], 17);
        let data: Vec<f64> =
            arr["data"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        for (i, row) in data.chunks(17).enumerate() {
            let t = &truth[&(key.clone(), i as u64)];
            assert!(close(row[0], t["pf"].as_f64().unwrap()));
            let axis = vec3(&t["axis"]);
            // rotation is row-major in row[4..13]; column 1 is (row[5], row[8], row[11]).
            assert!(
                (row[5] - axis[0]).abs() < 1e-9
                    && (row[8] - axis[1]).abs() < 1e-9
                    && (row[11] - axis[2]).abs() < 1e-9
            );
            let c = vec3(&t["center"]);
            assert!((0..3).all(|k| (row[13 + k] - c[k]).abs() < 1e-12));
        }
    }

    // Meshes: as many faces as dexnet stored.
    for key in &keys {
        let show = json(&run_dexnet(&db, &["show", key, "--json"]));
        let file = format!("{key}.obj");
        let m = &doc["mesh"][s(&mesh)][&file];
        let faces = m["faces"].as_array().map(|f| f.len() / 3);
        let vertices = m["vertices"].as_array().map(|v| v.len() / 3);
        assert_eq!(faces as Option<usize>, show["faces"].as_u64().map(|n| n as usize), "{file}");
        assert_eq!(
            vertices as Option<usize>,
            show["vertices"].as_u64().map(|n| n as usize),
            "{file}"
        );
    }
}

fn tree_bytes(p: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    if p.is_file() {
        out.insert(String::new(), std::fs::read(p).unwrap());
        return out;
    }
    let mut stack = vec![p.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let e = e.unwrap().path();
            if e.is_dir() {
                stack.push(e);
            } else {
                out.insert(
                    e.strip_prefix(p).unwrap().display().to_string(),
                    std::fs::read(&e).unwrap(),
                );
            }
        }
    }
    out
}

#[test]
fn a_release_exports_the_same_bytes_after_growth_rebuilds_and_removals() {
    let dir = tempfile::tempdir().unwrap();
    let db = dataset(dir.path());
    assert!(run_dexnet(&db, &["release", "create", "r1", "--with-sdf"]).status.success());
    let formats = [
        ("csv", "r.csv", &[][..]),
        ("npz", "r.npz", &["--sdf"][..]),
        ("acronym", "acr", &[][..]),
        ("graspnet", "gn", &[][..]),
        ("mesh", "m", &[][..]),
    ];
    let snapshot = |tag: &str| -> Vec<BTreeMap<String, Vec<u8>>> {
        formats
            .iter()
            .map(|(f, name, extra)| {
                let out = dir.path().join(format!("{tag}-{name}"));
                let mut e = vec!["--release", "r1"];
                e.extend_from_slice(extra);
                export(&db, f, &out, &e);
                tree_bytes(&out)
            })
            .collect()
    };
    let before = snapshot("before");
    // The live export differs from nothing yet; now change the dataset three ways.
    assert!(
        run_dexnet(&db, &["import", fixtures().join("meshes/torus_R04_r01.ply").to_str().unwrap()])
            .status
            .success()
    );
    assert!(
        run_dexnet(&db, &["build", "--grasps", "10", "--samples", "20", "--sdf-dim", "32"])
            .status
            .success()
    );
    assert!(run_dexnet(&db, &["rm", "shapes/mug_r04_h10"]).status.success());
    let after = snapshot("after");
    for ((f, _, _), (b, a)) in formats.iter().zip(before.iter().zip(&after)) {
        assert!(!b.is_empty());
        assert!(b == a, "the {f} export of release r1 changed");
    }
    // The live dataset's export does reflect the changes.
    let live = dir.path().join("live.csv");
    export(&db, "csv", &live, &[]);
    assert_ne!(std::fs::read(&live).unwrap(), before[0][""]);
    // Filters: objects by pattern, grasps by P_F.
    let some = dir.path().join("some.csv");
    export(&db, "csv", &some, &["--objects", "shapes/box*", "--min-pf", "0.5"]);
    let text = std::fs::read_to_string(&some).unwrap();
    assert!(text.lines().skip(1).all(|l| l.starts_with("shapes/box_04x06x10,")), "{text}");
}

//! Real grippers (issue 14): `build --gripper` stores the approaches of every grasp, marks grasps
//! wider than the hand, recomputes only the approaches when the gripper changes, refuses to merge
//! shards built for another gripper, and refuses bad description files with a sentence.

use std::path::{Path, PathBuf};

use dexnet::store::{Access, Store};

use crate::common::*;

const SMALL: [&str; 6] = ["--grasps", "16", "--samples", "10", "--sdf-dim", "40"];

fn imported(dir: &Path, name: &str) -> PathBuf {
    imported_with(dir, name, &[])
}

/// The mug and the box at their own metric size (`--scanned`), not rescaled to the sampler's
/// gripper: the 4 cm side of the box fits a Panda, the rescaled 8 cm one would not.
pub(crate) fn imported_metric(dir: &Path, name: &str) -> PathBuf {
    imported_with(dir, name, &["--scanned"])
}

fn imported_with(dir: &Path, name: &str, extra: &[&str]) -> PathBuf {
    let db = dir.join(name);
    assert!(run_dexnet(&db, &["init"]).status.success());
    let mug = fixtures().join("meshes/mug_r04_h10.obj");
    let bar = fixtures().join("meshes/box_04x06x10.obj");
    let mut args = vec!["import", mug.to_str().unwrap(), bar.to_str().unwrap()];
    args.extend(extra);
    let o = run_dexnet(&db, &args);
    assert!(o.status.success(), "{}", stderr(&o));
    db
}

fn build(db: &Path, gripper: &str) -> serde_json::Value {
    let mut args = vec!["build", "--json", "--stages", "sdf,grasps,quality,approaches"];
    args.extend(SMALL);
    args.extend(["--gripper", gripper]);
    let o = run_dexnet(db, &args);
    assert!(o.status.success(), "{}", stderr(&o));
    json(&o)
}

fn computed(doc: &serde_json::Value, stage: &str) -> u64 {
    doc["stages"].as_array().unwrap().iter().find(|s| s["stage"] == stage).unwrap()["computed"]
        .as_u64()
        .unwrap()
}

#[test]
fn a_gripper_change_recomputes_the_approaches_only_and_marks_wide_grasps() {
    let dir = tempfile::tempdir().unwrap();
    let db = imported(dir.path(), "a.redb");
    assert_eq!(computed(&build(&db, "panda"), "approaches"), 2);
    let before = {
        let s = Store::open(&db, Access::Read).unwrap();
        let r = s.read().unwrap();
        let mut n_wide = 0;
        for key in r.grasp_keys().unwrap() {
            let g = r.grasps(&key).unwrap().unwrap();
            let a = r.approaches(&key).unwrap().unwrap();
            assert_eq!(a.params.gripper, "panda");
            // Marked, not dropped: one approach record per grasp, in order.
            assert_eq!(a.approaches.len(), g.grasps.len());
            let labels = &g.quality.as_ref().expect("labelled").labels;
            for ((gr, ap), label) in g.grasps.iter().zip(&a.approaches).zip(labels) {
                assert_eq!(ap.fits, gr.width <= 0.08, "{key} grasp {}", gr.id);
                n_wide += !ap.fits as usize;
                if !ap.fits {
                    assert!(ap.free == 0 && ap.best.is_none() && ap.hand_successes == 0);
                }
                if let Some(b) = ap.best {
                    assert_eq!(ap.free >> b & 1, 1);
                }
                // The hand can only make a grasp less robust, sample for sample: its count is
                // the quality stage's (same samples, same jaws) less the samples it misses.
                assert!(ap.hand_successes <= ap.hand_samples);
                assert!(ap.hand_successes <= label.successes, "{key} grasp {}", gr.id);
                assert_eq!(ap.hand_samples, label.samples);
            }
        }
        assert!(n_wide > 0, "the mug and the box have grasps wider than the Panda opens");
        (r.grasps("meshes/mug_r04_h10").unwrap(), r.approaches("meshes/mug_r04_h10").unwrap())
    };
    // The same gripper again: nothing to do.
    assert_eq!(computed(&build(&db, "panda"), "approaches"), 0);
    // Another gripper: the approaches are recomputed, the grasps and their labels are not.
    let doc = build(&db, "robotiq-2f85");
    assert_eq!(computed(&doc, "approaches"), 2);
    assert_eq!(computed(&doc, "quality"), 0);
    let s = Store::open(&db, Access::Read).unwrap();
    let r = s.read().unwrap();
    assert_eq!(r.grasps("meshes/mug_r04_h10").unwrap(), before.0);
    let after = r.approaches("meshes/mug_r04_h10").unwrap().unwrap();
    assert_eq!(after.params.gripper, "robotiq-2f85");
    assert_ne!(Some(after), before.1);
    // `check` sees every approach record current.
    drop(r);
    drop(s);
    let o = run_dexnet(&db, &["check"]);
    assert!(o.status.success(), "{}{}", stdout(&o), stderr(&o));
}

#[test]
fn shards_built_for_another_gripper_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let main = imported(dir.path(), "main.redb");
    build(&main, "generic");
    let other = imported(dir.path(), "other.redb");
    build(&other, "panda");
    let o = run_dexnet(&main, &["merge", other.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(err.contains("other.redb") && err.contains("other parameters"), "{err}");
    assert!(err.contains("panda"), "the message shows the gripper: {err}");
}

#[test]
fn a_bad_gripper_file_is_one_sentence_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let db = imported(dir.path(), "a.redb");
    let file = dir.path().join("mine.toml");
    std::fs::write(&file, "name = \"mine\"\nmax_opening = 80\n[frame]\napproach = \"+z\"\nclosing = \"x\"\ntcp = [0, 0, 0.1]\n[finger]\nthickness = 0.01\nwidth = 0.02\nz = [0.05, 0.11]\n").unwrap();
    let o = run_dexnet(&db, &["build", "--gripper", file.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(err.contains("mine.toml") && err.contains("max_opening"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    let o = run_dexnet(&db, &["build", "--gripper", "franka"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("panda"), "{}", stderr(&o));
}

/// Runs tools/check_exports.py on `args` with the repository's Python readers, or prints why not.
fn read_exports(args: &[&str]) -> Option<serde_json::Value> {
    let Some(py) = python_with(&["numpy", "pandas", "h5py"]) else {
        let msg =
            "skipping the reader check: no python3 with numpy, pandas and h5py (tools/setup.sh)";
        assert!(std::env::var_os("CI").is_none(), "{msg}, and CI must run it");
        println!("{msg}");
        return None;
    };
    let o = std::process::Command::new(py)
        .arg(root().join("tools/check_exports.py"))
        .args(args)
        .output()
        .unwrap();
    assert!(o.status.success(), "check_exports.py: {}", String::from_utf8_lossy(&o.stderr));
    Some(serde_json::from_slice(&o.stdout).unwrap())
}

#[test]
fn csv_npz_and_show_report_each_grasps_approaches() {
    let dir = tempfile::tempdir().unwrap();
    let db = imported_metric(dir.path(), "a.redb");
    build(&db, "panda");
    // A third object built without the approach stage: its rows keep the same columns.
    let cyl = fixtures().join("meshes/cylinder_r02_h10.off");
    assert!(run_dexnet(&db, &["import", "--scanned", cyl.to_str().unwrap()]).status.success());
    let mut args = vec!["build", "--stages", "sdf,grasps,quality", "--gripper", "panda"];
    args.extend(SMALL);
    let o = run_dexnet(&db, &args);
    assert!(o.status.success(), "{}", stderr(&o));

    // The truth, from the records: per (key, id) the free count, the fit and the best direction.
    let mut truth = std::collections::BTreeMap::new();
    {
        let s = Store::open(&db, Access::Read).unwrap();
        let r = s.read().unwrap();
        for key in r.grasp_keys().unwrap() {
            let g = r.grasps(&key).unwrap().unwrap();
            let a = r.approaches(&key).unwrap();
            for (i, gr) in g.grasps.iter().enumerate() {
                let ap = a.as_ref().map(|a| &a.approaches[i]);
                let dir = ap.and_then(|ap| ap.best).map(|b| {
                    dexnet::gripper::approach::approach_at(
                        &gr.center.into(),
                        &gr.axis.into(),
                        b,
                        a.as_ref().unwrap().params.angles,
                    )
                });
                truth.insert(
                    (key.clone(), gr.id as u64),
                    (ap.map(|x| x.free.count_ones() as u64), ap.map(|x| x.fits), dir, gr.axis),
                );
            }
        }
    }
    assert_eq!(truth.keys().map(|k| &k.0).collect::<std::collections::BTreeSet<_>>().len(), 3);
    assert!(truth.values().any(|t| t.0.is_none()), "the cylinder has no approaches");
    assert!(truth.values().any(|t| t.0.is_some_and(|n| n > 0)), "some grasps have free approaches");
    assert!(truth.values().any(|t| t.1 == Some(false)), "some grasps are too wide");

    // show: free_approaches and fits on every ranked grasp when approaches exist.
    for key in ["meshes/mug_r04_h10", "meshes/box_04x06x10", "meshes/cylinder_r02_h10"] {
        let doc = json(&run_dexnet(&db, &["show", key, "--json", "--top", "1000"]));
        let grasps = doc["grasps"].as_array().unwrap();
        assert!(!grasps.is_empty(), "{key}");
        for g in grasps {
            let t = &truth[&(key.to_string(), g["id"].as_u64().unwrap())];
            assert_eq!(g["free_approaches"].as_u64(), t.0, "{key} {g}");
            assert_eq!(g["fits"].as_bool(), t.1, "{key} {g}");
        }
        let has = key != "meshes/cylinder_r02_h10";
        assert_eq!(doc["gripper"].as_str(), has.then_some("panda"), "{key}");
        let text = stdout(&run_dexnet(&db, &["show", key, "--top", "1000"]));
        assert_eq!(text.contains("free approaches") || text.contains("too wide"), has, "{text}");
    }

    let out = dir.path().join("out");
    std::fs::create_dir(&out).unwrap();
    let (csv, npz) = (out.join("g.csv"), out.join("g.npz"));
    for (f, p) in [("csv", &csv), ("npz", &npz)] {
        let o = run_dexnet(&db, &["export", "--format", f, "--out", p.to_str().unwrap()]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let Some(doc) = read_exports(&["--csv", csv.to_str().unwrap(), "--npz", npz.to_str().unwrap()])
    else {
        return;
    };
    let check = |key: &str, id: u64, dir: [Option<f64>; 3], free: bool, n: u64, fits: bool| {
        let t = &truth[&(key.to_string(), id)];
        assert_eq!(n, t.0.unwrap_or(0), "{key} {id}");
        assert_eq!(fits, t.1.unwrap_or(false), "{key} {id}");
        assert_eq!(free, t.2.is_some(), "{key} {id}");
        assert_eq!(free, n > 0, "{key} {id}: collision_free is some angle free");
        match t.2 {
            Some(d) => {
                let got = dir.map(|x| x.unwrap());
                for k in 0..3 {
                    assert!((got[k] - d[k]).abs() < 1e-12, "{key} {id}: {got:?} vs {d:?}");
                }
                let dot: f64 = (0..3).map(|k| got[k] * t.3[k]).sum();
                assert!(dot.abs() < 1e-9, "the approach is perpendicular to the closing axis");
            }
            None => assert!(dir.iter().all(Option::is_none), "{key} {id}: NaN without one"),
        }
    };
    let c = &doc["csv"][csv.to_str().unwrap()];
    assert_eq!(c["dtypes"]["collision_free"], "bool");
    assert_eq!(c["dtypes"]["fits"], "bool");
    assert_eq!(c["dtypes"]["free_approaches"], "int64");
    let rows = c["rows"].as_array().unwrap();
    assert_eq!(rows.len(), truth.len());
    for r in rows {
        check(
            r["key"].as_str().unwrap(),
            r["grasp_id"].as_u64().unwrap(),
            ["approach_x", "approach_y", "approach_z"].map(|n| r[n].as_f64()),
            r["collision_free"].as_bool().unwrap(),
            r["free_approaches"].as_u64().unwrap(),
            r["fits"].as_bool().unwrap(),
        );
    }
    let n = &doc["npz"][npz.to_str().unwrap()];
    assert_eq!(n["approach"]["shape"], serde_json::json!([truth.len(), 3]));
    assert_eq!(n["collision_free"]["dtype"], "bool");
    let data = |name: &str| n[name]["data"].as_array().unwrap().clone();
    let (ids, objs, dirs) = (data("grasp_id"), data("object_index"), data("approach"));
    for i in 0..truth.len() {
        let key = n["keys"]["data"][objs[i].as_u64().unwrap() as usize].as_str().unwrap();
        check(
            key,
            ids[i].as_u64().unwrap(),
            [0, 1, 2].map(|k| dirs[3 * i + k].as_f64()),
            data("collision_free")[i].as_bool().unwrap(),
            data("free_approaches")[i].as_u64().unwrap(),
            data("fits")[i].as_bool().unwrap(),
        );
    }
}

/// RGB pixels of a PNG file.
fn png_rgb(path: &Path) -> Vec<[u8; 3]> {
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = dec.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    buf.truncate(info.buffer_size());
    buf.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

#[test]
fn render_draws_the_hand_for_a_real_gripper_only() {
    let dir = tempfile::tempdir().unwrap();
    let generic = imported_metric(dir.path(), "generic.redb");
    build(&generic, "generic");
    let panda = imported_metric(dir.path(), "panda.redb");
    build(&panda, "panda");
    let key = "meshes/box_04x06x10";
    let render = |db: &Path, name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let mut args = vec!["render", key, "--out", out.to_str().unwrap(), "--json"];
        args.extend(extra);
        let o = run_dexnet(db, &args);
        assert!(o.status.success(), "{}", stderr(&o));
        (out, json(&o))
    };
    let (g, gdoc) = render(&generic, "generic.png", &[]);
    let (g0, _) = render(&generic, "generic-0.png", &["--hands", "0"]);
    let (p, pdoc) = render(&panda, "panda.png", &[]);
    let (p0, _) = render(&panda, "panda-0.png", &["--hands", "0"]);
    // The ideal jaws have no hand: the picture is the one without hands, byte for byte; and the
    // Panda's without hands is the generic one (same grasps, same labels).
    assert_eq!(std::fs::read(&g).unwrap(), std::fs::read(&g0).unwrap());
    assert_eq!(std::fs::read(&p0).unwrap(), std::fs::read(&g).unwrap());
    let drawn = |d: &serde_json::Value| {
        d["grasps"].as_array().unwrap().iter().filter(|g| g["hand"] == true).count()
    };
    assert_eq!(drawn(&gdoc), 0);
    assert_eq!(drawn(&pdoc), 3, "{pdoc}");
    // The hand is translucent blue: pixels tinted blue (the object is neutral grey, the grasps
    // green to red) appear around the grasps with the Panda only.
    let blue = |px: &[[u8; 3]]| {
        px.iter()
            .filter(|c| c[2] as i32 >= c[1] as i32 + 6 && c[2] as i32 >= c[0] as i32 + 10)
            .count()
    };
    let (gp, pp) = (png_rgb(&g), png_rgb(&p));
    assert_eq!(gp.len(), pp.len());
    assert!(blue(&gp) < 50, "generic: {} blue pixels", blue(&gp));
    assert!(blue(&pp) > 2000, "panda: {} blue pixels", blue(&pp));
    // A description that is not the stored hand is refused with a sentence.
    let out = dir.path().join("wrong.png");
    let o = run_dexnet(
        &panda,
        &["render", key, "--out", out.to_str().unwrap(), "--gripper", "robotiq-2f85"],
    );
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("not the hand"), "{}", stderr(&o));
    assert!(!out.exists());
}

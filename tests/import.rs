//! `dexnet import`, `ls`, `show` and `check` on real meshes, fixture meshes and broken files.

use std::collections::BTreeMap;
use std::path::Path;

use crate::common::*;

fn init(dir: &Path) -> std::path::PathBuf {
    let db = dir.join("d.redb");
    let o = run_dexnet(&db, &["init"]);
    assert!(o.status.success(), "{}", stderr(&o));
    db
}

#[test]
fn every_shared_mesh_imports_with_auto_layout() {
    let dir = tempfile::tempdir().unwrap();
    let db = init(dir.path());
    let meshes = shared_meshes();
    let o = run_dexnet(&db, &["import", meshes.to_str().unwrap(), "--json"]);
    let doc = json(&o);
    assert_eq!(doc["failed"], serde_json::json!([]), "{doc}");
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let imported = doc["imported"].as_u64().unwrap();

    let ls = json(&run_dexnet(&db, &["ls", "--json"]));
    let objects = ls["objects"].as_array().unwrap();
    assert_eq!(objects.len() as u64, imported);
    let mut per_dataset: BTreeMap<String, usize> = BTreeMap::new();
    for o in objects {
        *per_dataset.entry(o["dataset"].as_str().unwrap().to_string()).or_default() += 1;
        assert_eq!(o["stages"], serde_json::json!(["mesh"]));
    }
    // The counts the shared folder's README gives for each source.
    let expected: BTreeMap<String, usize> = [
        ("adversarial", 10),
        ("kit", 97),
        ("modelnet", 4),
        ("psb", 177),
        ("pybullet", 22),
        ("robosuite", 6),
        ("ycb", 7),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    assert_eq!(per_dataset, expected);

    // PSB objects carry their class from classification.cla; ModelNet its class and split.
    let by_key: BTreeMap<&str, &serde_json::Value> =
        objects.iter().map(|o| (o["key"].as_str().unwrap(), o)).collect();
    let psb_uncategorised =
        objects.iter().filter(|o| o["dataset"] == "psb" && o["category"].is_null()).count();
    assert_eq!(psb_uncategorised, 0);
    assert_eq!(by_key["modelnet/bathtub_0001"]["category"], "bathtub");
    let show = json(&run_dexnet(&db, &["show", "modelnet/bathtub_0001", "--json"]));
    assert_eq!(show["split"], "train");
    // Synthetic meshes are rescaled so the smallest side fits the gripper (0.8 of its width).
    let e: Vec<f64> = (0..3)
        .map(|i| {
            show["bbox"]["max"][i].as_f64().unwrap() - show["bbox"]["min"][i].as_f64().unwrap()
        })
        .collect();
    assert!((e[2] - 0.08).abs() < 1e-9 && e[0] >= e[1] && e[1] >= e[2], "{e:?}");
    // Scans keep their metric scale.
    let banana = json(&run_dexnet(&db, &["show", "ycb/banana", "--json"]));
    assert_eq!(banana["scale"], 1.0);
    assert_eq!(banana["scanned"], true);

    // Importing again changes nothing.
    let again = json(&run_dexnet(&db, &["import", meshes.to_str().unwrap(), "--json"]));
    assert_eq!(again["imported"], 0);
    assert_eq!(again["unchanged"].as_u64().unwrap(), imported);

    let check = run_dexnet(&db, &["check", "--json"]);
    assert_eq!(json(&check)["ok"], true, "{}", stdout(&check));
    assert_eq!(json(&check)["objects"].as_u64().unwrap(), imported);
}

#[test]
fn one_cube_in_every_format_gives_one_object() {
    let dir = tempfile::tempdir().unwrap();
    let db = init(dir.path());
    let formats = fixtures().join("formats");
    let o = run_dexnet(&db, &["import", formats.to_str().unwrap(), "--json"]);
    assert_eq!(json(&o)["failed"], serde_json::json!([]));
    let ls = json(&run_dexnet(&db, &["ls", "--json"]));
    let objects = ls["objects"].as_array().unwrap();
    assert!(objects.len() >= 7, "{ls}");
    let mut reference: Option<serde_json::Value> = None;
    for o in objects {
        let s = json(&run_dexnet(&db, &["show", o["key"].as_str().unwrap(), "--json"]));
        assert_eq!(s["watertight"], true, "{s}");
        assert_eq!(s["faces"], 12, "{s}");
        assert_eq!(s["vertices"], 8, "{s}");
        let summary = serde_json::json!({
            "area": (s["area"].as_f64().unwrap() * 1e9).round(),
            "volume": (s["volume"].as_f64().unwrap() * 1e12).round(),
            "bbox": s["bbox"]["max"].as_array().unwrap().iter().map(|v| (v.as_f64().unwrap() * 1e9).round()).collect::<Vec<_>>(),
        });
        match &reference {
            None => reference = Some(summary),
            Some(r) => assert_eq!(&summary, r, "{} differs", o["key"]),
        }
    }
}

#[test]
fn broken_files_are_reported_and_good_ones_imported() {
    let dir = tempfile::tempdir().unwrap();
    let db = init(dir.path());
    let mixed = dir.path().join("mixed");
    std::fs::create_dir(&mixed).unwrap();
    std::fs::copy(fixtures().join("formats/cube.obj"), mixed.join("good_cube.obj")).unwrap();
    std::fs::copy(fixtures().join("formats/cube_bin.stl"), mixed.join("good_cube_stl.stl"))
        .unwrap();
    let cube_off = std::fs::read(fixtures().join("formats/cube.off")).unwrap();
    let bad: Vec<(&str, Vec<u8>)> = vec![
        ("empty.obj", vec![]),
        ("truncated.off", cube_off[..cube_off.len() / 2].to_vec()),
        ("garbage.ply", (0..4096u32).map(|i| (i.wrapping_mul(2654435761) >> 13) as u8).collect()),
        ("nan.obj", b"v 0 0 0\nv 1 0 nan\nv 0 1 0\nf 1 2 3\n".to_vec()),
        ("infinite.off", b"OFF\n3 1 0\n0 0 0\n1 0 inf\n0 1 0\n3 0 1 2\n".to_vec()),
        ("out_of_range.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n".to_vec()),
        ("degenerate.obj", b"v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\nf 1 1 2\n".to_vec()),
        ("absurd.off", b"OFF\n1000000000000 1 0\n0 0 0\n".to_vec()),
        ("fourd.off", b"4OFF\n3 1 0\n0 0 0 0\n1 0 0 0\n0 1 0 0\n3 0 1 2\n".to_vec()),
    ];
    for (name, bytes) in &bad {
        std::fs::write(mixed.join(name), bytes).unwrap();
    }
    std::fs::create_dir(mixed.join("folder.obj")).unwrap();
    let locked = mixed.join("locked.stl");
    std::fs::copy(fixtures().join("formats/cube_ascii.stl"), &locked).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&locked, std::fs::Permissions::from_mode(0o000)).unwrap();
    // Root reads files whatever their mode; then the locked file is simply a good file.
    let locked_readable = std::fs::read(&locked).is_ok();

    let start = std::time::Instant::now();
    let o = run_dexnet(&db, &["import", mixed.to_str().unwrap(), "--json"]);
    assert!(
        start.elapsed().as_secs() < 60,
        "import of a small broken folder took {:?}",
        start.elapsed()
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let doc = json(&o);
    let failed: BTreeMap<String, String> = doc["failed"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            let p = f["path"].as_str().unwrap();
            (
                Path::new(p).file_name().unwrap().to_string_lossy().into_owned(),
                f["error"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    let mut expected: Vec<&str> = bad.iter().map(|(n, _)| *n).collect();
    expected.push("folder.obj");
    if !locked_readable {
        expected.push("locked.stl");
    }
    expected.sort();
    assert_eq!(failed.keys().map(String::as_str).collect::<Vec<_>>(), expected, "{failed:#?}");
    for (name, reason) in &failed {
        assert!(!reason.is_empty() && !reason.contains("panicked"), "{name}: {reason}");
    }
    assert!(failed["degenerate.obj"].contains("degenerate"), "{}", failed["degenerate.obj"]);
    assert!(failed["folder.obj"].contains("directory"), "{}", failed["folder.obj"]);
    assert!(
        failed["fourd.off"].contains("4OFF")
            || failed["fourd.off"].to_lowercase().contains("4-d")
            || failed["fourd.off"].to_lowercase().contains("dimension"),
        "{}",
        failed["fourd.off"]
    );
    let good = 2 + locked_readable as u64;
    assert_eq!(doc["imported"], good);

    // Without --json every failure is one line on stderr naming the file.
    let db2 = dir.path().join("d2.redb");
    assert!(run_dexnet(&db2, &["init"]).status.success());
    let o = run_dexnet(&db2, &["import", mixed.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    for name in failed.keys() {
        assert_eq!(
            err.lines().filter(|l| l.contains(name.as_str())).count(),
            1,
            "{name} in:\n{err}"
        );
    }
    assert!(stdout(&o).contains(&format!("imported {good}")), "{}", stdout(&o));
    let check = run_dexnet(&db, &["check", "--json"]);
    assert_eq!(json(&check)["ok"], true);
}

#[test]
fn same_key_with_new_content_needs_replace() {
    let dir = tempfile::tempdir().unwrap();
    let db = init(dir.path());
    let folder = dir.path().join("objs");
    std::fs::create_dir(&folder).unwrap();
    let f = folder.join("thing.obj");
    std::fs::copy(fixtures().join("formats/cube.obj"), &f).unwrap();
    assert_eq!(json(&run_dexnet(&db, &["import", f.to_str().unwrap(), "--json"]))["imported"], 1);
    let before = json(&run_dexnet(&db, &["show", "objs/thing", "--json"]));
    // Same bytes again: a no-op.
    let o = json(&run_dexnet(&db, &["import", f.to_str().unwrap(), "--json"]));
    assert_eq!((o["imported"].as_u64(), o["unchanged"].as_u64()), (Some(0), Some(1)));
    // New bytes under the same key: refused, then replaced with --replace.
    let mut text = std::fs::read_to_string(&f).unwrap();
    text.push_str("\n# edited\nv 9 9 9\n");
    std::fs::write(&f, text).unwrap();
    let o = run_dexnet(&db, &["import", f.to_str().unwrap(), "--json"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(json(&o)["failed"][0]["error"].as_str().unwrap().contains("--replace"));
    let o = run_dexnet(&db, &["import", f.to_str().unwrap(), "--replace", "--json"]);
    assert_eq!(json(&o)["imported"], 1);
    let after = json(&run_dexnet(&db, &["show", "objs/thing", "--json"]));
    assert_ne!(before["content_hash"], after["content_hash"]);
    assert!(after["generation"].as_u64() > before["generation"].as_u64());
}

#[test]
fn killed_import_leaves_a_database_that_checks() {
    let dir = tempfile::tempdir().unwrap();
    let meshes = shared_meshes();
    let spawn = |db: &Path| {
        std::process::Command::new(env!("CARGO_BIN_EXE_dexnet"))
            .arg("--db")
            .arg(db)
            .args(["import", meshes.to_str().unwrap(), "--json"])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap()
    };
    // Time one whole import, then kill others at fractions of that time.
    let full_dir = dir.path().join("full");
    std::fs::create_dir(&full_dir).unwrap();
    let full_db = init(&full_dir);
    let t0 = std::time::Instant::now();
    assert!(spawn(&full_db).wait().unwrap().success());
    let full = t0.elapsed();
    let total = json(&run_dexnet(&full_db, &["ls", "--json"]))["objects"].as_array().unwrap().len();

    let db = init(dir.path());
    let mut partial = 0;
    for (trial, frac) in [0.3, 0.6, 0.9].into_iter().enumerate() {
        let mut child = spawn(&db);
        std::thread::sleep(full.mul_f64(frac));
        // While the import writes, a reader sees a snapshot.
        let ls = run_dexnet(&db, &["ls", "--json"]);
        assert!(ls.status.success(), "{}", stderr(&ls));
        let _ = child.kill(); // SIGKILL
        let _ = child.wait();
        let o = run_dexnet(&db, &["check", "--json"]);
        assert_eq!(json(&o)["ok"], true, "trial {trial}: {}", stdout(&o));
        let n = json(&run_dexnet(&db, &["ls", "--json"]))["objects"].as_array().unwrap().len();
        partial += (n < total) as usize;
    }
    assert!(partial > 0, "no kill landed before the import finished; the test proved nothing");
    // The resumed import completes the set.
    let o = run_dexnet(&db, &["import", meshes.to_str().unwrap(), "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let n = json(&run_dexnet(&db, &["ls", "--json"]))["objects"].as_array().unwrap().len();
    assert_eq!(n, total);
}

/// The fixture cube: 0.05 m on a side.
fn cube() -> std::path::PathBuf {
    fixtures().join("formats/cube.obj")
}

#[test]
fn urdf_objects_import_at_their_scale() {
    let dir = tempfile::tempdir().unwrap();
    let set = dir.path().join("objects");
    // Scales 0.6 and 1.2 of the 5 cm cube: 3 and 6 cm.
    for (name, scale) in [("small", 0.6), ("large", 1.2)] {
        let d = set.join(name);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::copy(cube(), d.join("cube.obj")).unwrap();
        std::fs::write(
            d.join(format!("{name}.urdf")),
            format!(
                r#"<robot name="{name}"><link name="base"><visual><geometry>
                   <mesh filename="cube.obj" scale="{scale} {scale} {scale}"/></geometry></visual></link></robot>"#
            ),
        )
        .unwrap();
    }
    std::fs::write(set.join("notes.txt"), "not an object").unwrap();
    let db = init(dir.path());
    let o = run_dexnet(&db, &["import", set.to_str().unwrap(), "--layout", "urdf", "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let doc = json(&o);
    assert_eq!(
        doc["keys"],
        serde_json::json!(["objects/large/large", "objects/small/small"]),
        "{doc}"
    );
    for (key, side) in [("objects/small/small", 0.03), ("objects/large/large", 0.06)] {
        let show = json(&run_dexnet(&db, &["show", key, "--json"]));
        assert_eq!(show["format"], "urdf", "{show}");
        assert_eq!(show["scanned"], true, "a URDF's size is kept: {show}");
        let (lo, hi) = (&show["bbox"]["min"], &show["bbox"]["max"]);
        for k in 0..3 {
            let extent = hi[k].as_f64().unwrap() - lo[k].as_f64().unwrap();
            assert!((extent - side).abs() < 1e-6, "{key}: extent {extent}, want {side}");
        }
    }
    // A URDF whose mesh is missing is reported, the rest imported.
    std::fs::write(set.join("small/broken.urdf"), r#"<robot name="b"><link name="l"><visual><geometry><mesh filename="gone.obj"/></geometry></visual></link></robot>"#).unwrap();
    let o = run_dexnet(&db, &["import", set.to_str().unwrap(), "--layout", "urdf", "--json"]);
    assert_eq!(o.status.code(), Some(1));
    let doc = json(&o);
    assert!(
        doc["failed"][0]["error"].as_str().unwrap().contains("gone.obj cannot be read"),
        "{doc}"
    );
    assert_eq!(doc["unchanged"], 2, "{doc}");
}

#[test]
fn a_manifest_names_keys_and_categories() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    std::fs::create_dir_all(data.join("cups")).unwrap();
    std::fs::copy(cube(), data.join("cups/a.obj")).unwrap();
    std::fs::copy(fixtures().join("meshes/sphere_r02.obj"), data.join("cups/b.obj")).unwrap();
    std::fs::write(data.join("readme.txt"), "x").unwrap();
    let table = data.join("list.tsv");
    std::fs::write(
        &table,
        "file\tkey\tcategory\tscanned\n\
         cups/a.obj\tmine/cube\tbox\tno\n\
         cups/b.obj\t\tcup\tyes\n\
         readme.txt\t\t\t\n\
         cups/a.obj\tmine/other\tbox\tmaybe\n",
    )
    .unwrap();
    let db = init(dir.path());
    let o = run_dexnet(&db, &["import", "--manifest", table.to_str().unwrap(), "--json"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let doc = json(&o);
    assert_eq!(doc["keys"], serde_json::json!(["mine/cube", "cups/b"]), "{doc}");
    let failed: Vec<&str> =
        doc["failed"].as_array().unwrap().iter().map(|f| f["error"].as_str().unwrap()).collect();
    assert_eq!(failed.len(), 2, "{doc}");
    assert!(failed.iter().any(|e| e.starts_with("row 4: readme.txt is not a mesh")), "{failed:?}");
    assert!(failed.iter().any(|e| e.starts_with("row 5: scanned \"maybe\"")), "{failed:?}");
    let ls = json(&run_dexnet(&db, &["ls", "--json"]));
    let cats: BTreeMap<String, String> = ls["objects"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| (o["key"].as_str().unwrap().into(), o["category"].as_str().unwrap().into()))
        .collect();
    assert_eq!(cats["mine/cube"], "box");
    assert_eq!(cats["cups/b"], "cup");
    assert_eq!(json(&run_dexnet(&db, &["show", "cups/b", "--json"]))["scanned"], true);
    // The table of the shared corpus reads as one, too (its first rows).
    let corpus = shared_meshes().parent().unwrap().join("corpus/manifest.tsv");
    if corpus.exists() {
        let head: String = std::fs::read_to_string(&corpus)
            .unwrap()
            .lines()
            .take(4)
            .map(|l| format!("{l}\n"))
            .collect();
        // Paths are relative to the table: a copy of its head beside a link to the corpus.
        std::os::unix::fs::symlink(corpus.parent().unwrap(), dir.path().join("corpus")).unwrap();
        let fixed: String = head
            .lines()
            .enumerate()
            .map(|(i, l)| {
                let mut f: Vec<String> = l.split('\t').map(str::to_string).collect();
                if i > 0 {
                    f[2] = format!("corpus/{}", f[2]);
                }
                format!("{}\n", f.join("\t"))
            })
            .collect();
        let copy = dir.path().join("corpus-head.tsv");
        std::fs::write(&copy, fixed).unwrap();
        let db2 = dir.path().join("corpus.redb");
        assert!(run_dexnet(&db2, &["init"]).status.success());
        let o = run_dexnet(&db2, &["import", "--manifest", copy.to_str().unwrap(), "--json"]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        let ls = json(&run_dexnet(&db2, &["ls", "--json"]));
        assert_eq!(ls["objects"].as_array().unwrap().len(), 3, "{ls}");
        for o in ls["objects"].as_array().unwrap() {
            assert!(o["key"].as_str().unwrap().starts_with("corpus/"), "{o}");
            assert!(o["category"].is_string() && o["dataset"].is_string(), "{o}");
        }
    }
}

//! Features, embeddings and `dexnet similar` on the fixture meshes: neighbours against a
//! brute-force search over the stored embeddings, `--mesh` leaving the database unchanged,
//! `check` catching an index that disagrees with its embeddings, and the missing-runtime advice.

use std::path::{Path, PathBuf};

use dexnet::store::{Access, Store};

use crate::common::*;

const FAST: &[&str] = &["--grasps", "20", "--samples", "20", "--sdf-dim", "48"];

fn built(dir: &Path, name: &str) -> PathBuf {
    let db = dir.join(name);
    assert!(run_dexnet(&db, &["init"]).status.success());
    let o = run_dexnet(&db, &["import", fixtures().join("meshes").to_str().unwrap(), "--json"]);
    assert_eq!(json(&o)["failed"], serde_json::json!([]), "{}", stdout(&o));
    let mut args = vec!["build", "--json"];
    args.extend_from_slice(FAST);
    let o = run_dexnet(&db, &args);
    assert!(o.status.success(), "{}{}", stdout(&o), stderr(&o));
    db
}

fn l2(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f32>().sqrt()
}

fn digest(db: &Path) -> String {
    json(&run_dexnet(db, &["check", "--digest", "--json"]))["digest"].as_str().unwrap().to_string()
}

#[test]
fn similar_matches_brute_force_and_mesh_queries_change_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let db = built(dir.path(), "d.redb");
    let embeddings: Vec<(String, Vec<f32>)> = {
        let s = Store::open(&db, Access::Read).unwrap();
        let r = s.read().unwrap();
        r.embeddings().unwrap().into_iter().map(|(k, e)| (k, e.unwrap().embedding)).collect()
    };
    assert_eq!(embeddings.len(), 13);
    assert!(embeddings.iter().all(|(_, e)| e.len() == 100 && e.iter().all(|x| x.is_finite())));

    let query = "meshes/box_04x06x10";
    let doc = json(&run_dexnet(&db, &["similar", query, "-k", "5", "--json"]));
    assert_eq!(doc["query"], query);
    let got: Vec<(String, f64)> = doc["neighbors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| (n["key"].as_str().unwrap().to_string(), n["distance"].as_f64().unwrap()))
        .collect();
    let q = &embeddings.iter().find(|(k, _)| k == query).unwrap().1;
    let mut exact: Vec<(String, f32)> =
        embeddings.iter().filter(|(k, _)| k != query).map(|(k, e)| (k.clone(), l2(q, e))).collect();
    exact.sort_by(|a, b| a.1.total_cmp(&b.1));
    assert_eq!(got.len(), 5);
    for ((gk, gd), (ek, ed)) in got.iter().zip(&exact) {
        assert_eq!(gk, ek, "{doc}");
        assert!((gd - *ed as f64).abs() < 1e-4, "{gd} vs {ed}");
    }
    // More neighbours than there are other objects: all of them, never the query.
    let all = json(&run_dexnet(&db, &["similar", query, "-k", "50", "--json"]));
    assert_eq!(all["neighbors"].as_array().unwrap().len(), 12);

    // The mug's own file, as a query from outside: it finds the stored mug at distance ~0, and
    // the database is not changed.
    let before = digest(&db);
    let mug = fixtures().join("meshes/mug_r04_h10.obj");
    let o = run_dexnet(&db, &["similar", "--mesh", mug.to_str().unwrap(), "-k", "3", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let doc = json(&o);
    assert_eq!(doc["neighbors"][0]["key"], "meshes/mug_r04_h10", "{doc}");
    assert!(doc["neighbors"][0]["distance"].as_f64().unwrap() < 1e-3, "{doc}");
    assert_eq!(digest(&db), before);

    // Removing an object takes it out of the index in the same transaction.
    assert!(run_dexnet(&db, &["rm", "meshes/mug_r04_h10"]).status.success());
    let o = run_dexnet(&db, &["check", "--json"]);
    assert_eq!(json(&o)["ok"], true, "{}", stdout(&o));
    let doc =
        json(&run_dexnet(&db, &["similar", "--mesh", mug.to_str().unwrap(), "-k", "20", "--json"]));
    assert!(
        doc["neighbors"].as_array().unwrap().iter().all(|n| n["key"] != "meshes/mug_r04_h10"),
        "{doc}"
    );
    assert_eq!(doc["neighbors"].as_array().unwrap().len(), 12);

    let o = run_dexnet(&db, &["similar", "no/such", "--json"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("no object \"no/such\""), "{}", stderr(&o));
}

#[test]
fn features_are_stored_per_grasp_and_check_catches_a_stale_index() {
    let dir = tempfile::tempdir().unwrap();
    let db = built(dir.path(), "d.redb");
    {
        let s = Store::open(&db, Access::Read).unwrap();
        let r = s.read().unwrap();
        let f = r.features("meshes/box_04x06x10").unwrap().unwrap();
        let g = r.grasps("meshes/box_04x06x10").unwrap().unwrap();
        assert_eq!(f.len, 4 * 13 * 13);
        assert_eq!(f.valid.len(), g.grasps.len());
        assert!(f.valid.iter().filter(|&&v| v).count() * 10 >= 9 * f.valid.len(), "{:?}", f.valid);
        // Each valid grasp's gradients are finite and show the surface (not all fill values).
        for (i, _) in f.valid.iter().enumerate().filter(|(_, v)| **v) {
            let v = &f.values[i * f.len as usize..][..f.len as usize];
            assert!(v.iter().all(|x| x.is_finite()) && v.iter().any(|x| *x != 0.0), "grasp {i}");
        }
    }
    // Tamper with one stored embedding: the index no longer agrees, and check says which.
    {
        let s = Store::open(&db, Access::Write).unwrap();
        let mut e = s.read().unwrap().embedding("meshes/sphere_r04").unwrap().unwrap();
        e.embedding[0] += 1.0;
        let mut tx = s.write().unwrap();
        tx.put_embedding("meshes/sphere_r04", &e).unwrap();
        tx.commit().unwrap();
    }
    let o = run_dexnet(&db, &["check", "--json"]);
    assert_eq!(o.status.code(), Some(1));
    let doc = json(&o);
    assert!(
        doc["problems"]
            .as_array()
            .unwrap()
            .iter()
            .any(|p| p.as_str().unwrap().contains("meshes/sphere_r04's vector differs")),
        "{doc}"
    );
    // A refit repairs it.
    let o = run_dexnet(&db, &["build", "--refit-pca", "--json", "--stages", "index"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(json(&run_dexnet(&db, &["check", "--json"]))["ok"], true);
}

#[test]
fn a_missing_runtime_says_how_to_install_it() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("d.redb");
    assert!(run_dexnet(&db, &["init"]).status.success());
    let cube = fixtures().join("formats/cube.obj");
    assert!(run_dexnet(&db, &["import", cube.to_str().unwrap()]).status.success());
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_dexnet"))
        .args(["--db", db.to_str().unwrap(), "build", "--stages", "embedding"])
        .env("ORT_DYLIB_PATH", dir.path().join("nowhere/libonnxruntime.so"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(
        err.contains("embedding stage did not run")
            && err.contains("pip install --target .ort onnxruntime"),
        "{err}"
    );
    let o = run_dexnet(&db, &["similar", "formats/cube"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("no similarity index yet: run `dexnet build`"), "{}", stderr(&o));
}

#[test]
fn readers_answer_during_a_build() {
    let dir = tempfile::tempdir().unwrap();
    let db = built(dir.path(), "d.redb");
    // Rebuild the grasps and labels with another seed and many samples (a build of minutes)
    // while readers come and go.
    let args = [
        "--db",
        db.to_str().unwrap(),
        "build",
        "--seed",
        "9",
        "--grasps",
        "20",
        "--samples",
        "50000",
        "--sdf-dim",
        "48",
        "--jobs",
        "1",
    ];
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_dexnet"))
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(300));
    let csv = dir.path().join("g.csv");
    let others: [Vec<&str>; 3] = [
        vec!["similar", "meshes/box_04x06x10", "--json"],
        vec!["export", "--format", "csv", "--out", csv.to_str().unwrap(), "--force"],
        vec!["check", "--json"],
    ];
    for round in 0..20 {
        for r in [vec!["ls", "--json"], vec!["show", "meshes/box_04x06x10", "--json"]] {
            let t0 = std::time::Instant::now();
            let o = run_dexnet(&db, &r);
            let took = t0.elapsed();
            assert!(o.status.success(), "`dexnet {}` during a build: {}", r.join(" "), stderr(&o));
            assert!(
                took < std::time::Duration::from_secs(2),
                "`dexnet {}` took {took:?} during a build",
                r.join(" ")
            );
            if r[0] == "ls" {
                // A snapshot: every listed object is whole.
                for obj in json(&o)["objects"].as_array().unwrap() {
                    assert_eq!(obj["stages"][0], "mesh", "{obj}");
                }
            }
        }
        if round % 5 == 0 {
            for r in &others {
                let o = run_dexnet(&db, r);
                assert!(
                    o.status.success(),
                    "`dexnet {}` during a build: {}",
                    r.join(" "),
                    stderr(&o)
                );
            }
        }
    }
    assert!(
        child.try_wait().unwrap().is_none(),
        "the build ended before the readers were done: make it longer"
    );
    // A second writer is still refused at once, naming the reason.
    let o = run_dexnet(&db, &["build"]);
    assert!(!o.status.success() && stderr(&o).contains("busy"), "{}", stderr(&o));
    let _ = child.kill();
    let _ = child.wait();
    assert_eq!(json(&run_dexnet(&db, &["check", "--json"]))["ok"], true);
}

/// Issue 17: a database embedded with the earlier default model (`dexnet-mvcnn32-v1`, whose
/// builds wrote no `embedding_model` key) keeps that model and says so, rather than being
/// relabelled as the new default; `build --model dexnet-mvcnn32-v2` moves it over, index and all.
#[test]
fn a_database_embedded_with_the_earlier_model_keeps_it_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("old.redb");
    assert!(run_dexnet(&db, &["init"]).status.success());
    let o = run_dexnet(&db, &["import", fixtures().join("meshes").to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let mut args = vec!["build", "--json", "--model", "dexnet-mvcnn32-v1"];
    args.extend_from_slice(FAST);
    let o = run_dexnet(&db, &args);
    assert!(o.status.success(), "{}{}", stdout(&o), stderr(&o));
    // What the earlier dexnet left: v1 records and no `embedding_model` key.
    {
        let d = redb::Database::open(&db).unwrap();
        let w = d.begin_write().unwrap();
        w.open_table(dexnet::store::tables::META).unwrap().remove("embedding_model").unwrap();
        w.commit().unwrap();
    }
    let before = digest(&db);

    let stats = json(&run_dexnet(&db, &["stats", "--json"]));
    assert_eq!(stats["embedding_model"]["name"], "dexnet-mvcnn32-v1", "{stats}");
    assert_eq!(stats["embedding_model"]["default"], false, "{stats}");
    let o = run_dexnet(&db, &["stats"]);
    assert!(
        stdout(&o).contains("dexnet-mvcnn32-v1")
            && stdout(&o).contains("new databases get dexnet-mvcnn32-v2"),
        "{}",
        stdout(&o)
    );

    // A plain build has nothing to do: no silent re-embedding with the new default.
    let mut args = vec!["build", "--json"];
    args.extend_from_slice(FAST);
    let doc = json(&run_dexnet(&db, &args));
    for s in doc["stages"].as_array().unwrap() {
        assert_eq!(s["computed"], 0, "{doc}");
    }
    assert_eq!(doc["embedding_model"]["name"], "dexnet-mvcnn32-v1", "{doc}");
    assert_eq!(digest(&db), before);
    let o = run_dexnet(&db, &["similar", "meshes/box_04x06x10", "-k", "3"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("by model dexnet-mvcnn32-v1"), "{}", stdout(&o));
    let doc = json(&run_dexnet(&db, &["similar", "meshes/box_04x06x10", "-k", "3", "--json"]));
    assert_eq!(doc["model"]["name"], "dexnet-mvcnn32-v1", "{doc}");
    let mesh = fixtures().join("meshes/box_04x06x10.obj");
    let o = run_dexnet(&db, &["similar", "--mesh", mesh.to_str().unwrap(), "-k", "1", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));

    // Asked for, the new default re-embeds every object and rebuilds the index with it.
    let mut args = vec!["build", "--json", "--model", "dexnet-mvcnn32-v2"];
    args.extend_from_slice(FAST);
    let doc = json(&run_dexnet(&db, &args));
    let embedding =
        doc["stages"].as_array().unwrap().iter().find(|s| s["stage"] == "embedding").unwrap();
    assert_eq!(embedding["computed"], 13, "{doc}");
    assert_eq!(doc["embedding_model"]["default"], true, "{doc}");
    let stats = json(&run_dexnet(&db, &["stats", "--json"]));
    assert_eq!(stats["embedding_model"]["name"], "dexnet-mvcnn32-v2", "{stats}");
    let doc = json(&run_dexnet(&db, &["similar", "meshes/box_04x06x10", "-k", "3", "--json"]));
    assert_eq!(doc["model"]["name"], "dexnet-mvcnn32-v2", "{doc}");
    let o = run_dexnet(&db, &["check", "--json"]);
    assert_eq!(json(&o)["ok"], true, "{}", stdout(&o));
}

//! Releases: a named version whose contents never change, whatever happens to the dataset.

use crate::common::*;

const FAST: &[&str] = &["--grasps", "20", "--samples", "40", "--sdf-dim", "40"];

#[test]
fn a_release_survives_growth_rebuilds_and_removals() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("d.redb");
    assert!(run_dexnet(&db, &["init"]).status.success());
    let boxes = dir.path().join("boxes");
    std::fs::create_dir(&boxes).unwrap();
    for f in ["box_04x06x10.obj", "box_08x08x08.stl", "sphere_r04.off"] {
        std::fs::copy(fixtures().join("meshes").join(f), boxes.join(f)).unwrap();
    }
    assert!(run_dexnet(&db, &["import", boxes.to_str().unwrap()]).status.success());
    let mut b = vec!["build"];
    b.extend_from_slice(FAST);
    assert!(run_dexnet(&db, &b).status.success());
    let created =
        json(&run_dexnet(&db, &["release", "create", "v1", "--note", "three shapes", "--json"]));
    assert_eq!(created["objects"], 3);
    assert_eq!(created["grasps"].as_u64(), created["labelled_grasps"].as_u64());
    assert!(created["grasps"].as_u64().unwrap() > 0);
    let o = run_dexnet(&db, &["release", "create", "v1"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("already exists"), "{}", stderr(&o));

    // Grow, rebuild with other parameters, remove an object.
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
    let o = run_dexnet(&db, &["rm", "boxes/sphere_r04", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run_dexnet(&db, &["rm", "boxes/nope"]);
    assert_eq!(o.status.code(), Some(1));

    let shown = json(&run_dexnet(&db, &["release", "show", "v1", "--json"]));
    assert_eq!(shown, created, "the release changed");
    let list = json(&run_dexnet(&db, &["release", "list", "--json"]));
    assert_eq!(list["releases"].as_array().unwrap().len(), 1);
    let check = json(&run_dexnet(&db, &["check", "--json"]));
    assert_eq!(check["ok"], true, "{check}");
    let o = run_dexnet(&db, &["release", "show", "v2"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("release list"), "{}", stderr(&o));
}

/// The store itself refuses a second release of one name, whoever asks (the command line, the
/// Python package, the viewer): the first one stays as it was.
#[test]
fn the_store_refuses_to_overwrite_a_release() {
    use dexnet::store::{Store, StoreError};
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("d.redb");
    let store = Store::create(&db).unwrap();
    let snapshot = store.read().unwrap();
    let mut tx = store.write().unwrap();
    let first = tx.create_release(&snapshot, "v1", Some("first"), false, 1).unwrap();
    tx.commit().unwrap();
    let snapshot = store.read().unwrap();
    let mut tx = store.write().unwrap();
    let again = tx.create_release(&snapshot, "v1", Some("second"), true, 2);
    assert!(
        matches!(&again, Err(StoreError::ReleaseExists { name, .. }) if name == "v1"),
        "{again:?}"
    );
    drop(tx);
    assert_eq!(store.read().unwrap().release("v1").unwrap(), Some(first));
    for bad in ["", "a/b", "tab\there"] {
        let mut tx = store.write().unwrap();
        let r = tx.create_release(&snapshot, bad, None, false, 3);
        assert!(matches!(r, Err(StoreError::BadReleaseName { .. })), "{bad:?}: {r:?}");
    }
}

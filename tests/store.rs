//! The database file: creation, versions, the committed fixture database, damaged files.

use crate::common::*;

#[test]
fn init_twice_is_refused_and_other_files_are_not_databases() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("d.redb");
    let o = run_dexnet(&db, &["init"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run_dexnet(&db, &["init"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("already exists"), "{}", stderr(&o));

    let junk = dir.path().join("junk.redb");
    std::fs::write(&junk, b"this is not a database at all, just some text").unwrap();
    let o = run_dexnet(&junk, &["ls"]);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(err.contains("junk.redb") && err.contains("not a dexnet database"), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");

    let missing = dir.path().join("missing.redb");
    let o = run_dexnet(&missing, &["ls"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("dexnet init"), "{}", stderr(&o));
}

#[test]
fn usage_errors_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let o = run_dexnet(&dir.path().join("d.redb"), &["frobnicate"]);
    assert_eq!(o.status.code(), Some(2));
}

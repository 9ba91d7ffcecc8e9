//! Helpers shared by the integration tests: fixture paths and running the `dexnet` binary.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn fixtures() -> PathBuf {
    root().join("fixtures")
}

/// The shared real meshes beside the repository.
pub fn shared_meshes() -> PathBuf {
    root().join("../shared/meshes")
}

/// Runs the built `dexnet` binary with `--db db` and the given arguments.
pub fn run_dexnet(db: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dexnet"))
        .arg("--db")
        .arg(db)
        .args(args)
        .env_remove("DEXNET_DB")
        .output()
        .expect("running the dexnet binary")
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Parses stdout as exactly one JSON document.
pub fn json(o: &Output) -> serde_json::Value {
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("stdout is not one JSON document ({e}): {}", stdout(o)))
}

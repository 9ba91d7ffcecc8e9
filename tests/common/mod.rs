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
    serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("stdout is not one JSON document ({e}): {}", stdout(o)))
}

/// A Python interpreter that imports every module in `modules`: `DEXNET_PYTHON`, the repository's
/// `.venv` (made by `.ci/run`), `~/peers/.venv`, then `python3`.
pub fn python_with(modules: &[&str]) -> Option<PathBuf> {
    let mut candidates: Vec<PathBuf> = Vec::new();
    if let Ok(p) = std::env::var("DEXNET_PYTHON") {
        candidates.push(p.into());
    }
    candidates.push(root().join(".venv/bin/python"));
    if let Ok(home) = std::env::var("HOME") {
        candidates.push(PathBuf::from(home).join("peers/.venv/bin/python"));
    }
    candidates.push("python3".into());
    let probe = format!("import {}", modules.join(", "));
    candidates.into_iter().find(|py| {
        Command::new(py).arg("-c").arg(&probe).output().is_ok_and(|o| o.status.success())
    })
}

//! Cargo build script: records the git commit dexnet is built from, for `dexnet --version`
//! ("unknown" outside a git checkout, e.g. from a crates.io package).

use std::process::Command;

fn main() {
    let git = |args: &[&str]| {
        Command::new("git")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    let commit = git(&["rev-parse", "--short=12", "HEAD"]).unwrap_or_else(|| "unknown".into());
    // Uncommitted changes are not noted: telling would mean rerunning this on every build.
    println!("cargo:rustc-env=DEXNET_COMMIT={commit}");
    // `--git-path` rather than `--git-dir`/ref: in a `git worktree` the branch file lives in the
    // main checkout's git directory, and a path that does not exist makes Cargo rerun this script
    // (and rebuild the crate) on every build.
    if let Some(head) = git(&["rev-parse", "--git-path", "HEAD"]) {
        println!("cargo:rerun-if-changed={head}");
        if let Some(r) = git(&["symbolic-ref", "-q", "HEAD"])
            && let Some(path) = git(&["rev-parse", "--git-path", &r])
        {
            println!("cargo:rerun-if-changed={path}");
        }
    }
    println!("cargo:rerun-if-changed=tools/build.rs");
}

//! Issue 14, checked by someone else's code: the ACRONYM export's collision-free poses, loaded
//! with h5py and tested with python-fcl (tools/check_collisions.py) against the exported mesh and
//! box models of the Franka Hand and the Robotiq 2F-85 typed in the script from the makers'
//! published dimensions. The fixture mug and box are imported at their metric size.

use std::path::Path;

use crate::common::*;
use crate::gripper::imported_metric;

const SMALL: [&str; 6] = ["--grasps", "24", "--samples", "10", "--sdf-dim", "40"];

/// Runs the checker on an ACRONYM folder and parses its report.
fn check(py: &Path, dir: &Path, gripper: &str) -> serde_json::Value {
    let o = std::process::Command::new(py)
        .arg(root().join("tools/check_collisions.py"))
        .args(["--acronym", dir.to_str().unwrap(), "--gripper", gripper])
        .output()
        .unwrap();
    assert!(o.status.success(), "check_collisions.py: {}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

fn build_and_export(dir: &Path, gripper: &str, threshold: &str) -> std::path::PathBuf {
    let db = dir.join(format!("{gripper}.redb"));
    if !db.exists() {
        let db2 = imported_metric(dir, &format!("{gripper}.redb"));
        let mut args = vec!["build", "--stages", "sdf,grasps,quality,approaches", "--gripper"];
        args.push(gripper);
        args.extend(SMALL);
        let o = run_dexnet(&db2, &args);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let out = dir.join(format!("acronym-{gripper}-{threshold}"));
    let o = run_dexnet(
        &db,
        &[
            "export",
            "--format",
            "acronym",
            "--out",
            out.to_str().unwrap(),
            "--pf-threshold",
            threshold,
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    out
}

#[test]
fn python_fcl_finds_the_exported_hand_poses_collision_free() {
    let Some(py) = python_with(&["numpy", "h5py", "fcl"]) else {
        let msg = "skipping the python-fcl check: no python3 with numpy, h5py and python-fcl (tools/setup.sh installs them)";
        assert!(std::env::var_os("CI").is_none(), "{msg}, and CI must run it");
        println!("{msg}");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    for gripper in ["panda", "robotiq-2f85"] {
        // Threshold 0 labels every pose that has a collision-free approach 1 (the rest are 0):
        // every pose dexnet claims the hand reaches. The default 0.5 is what users get.
        for threshold in ["0", "0.5"] {
            let out = build_and_export(dir.path(), gripper, threshold);
            let r = check(&py, &out, gripper);
            let (poses, free, far) = (
                r["poses"].as_u64().unwrap(),
                r["free"].as_u64().unwrap(),
                r["far"].as_u64().unwrap(),
            );
            println!("{gripper} (threshold {threshold}): {r}");
            assert_eq!(r["files"], 2, "{r}");
            // The files name the hand their poses are for.
            assert_eq!(r["gripper_types"], serde_json::json!([gripper]), "{r}");
            if threshold == "0" {
                assert!(poses >= 10, "{gripper}: too few collision-free poses to check: {r}");
            }
            assert!(free * 100 >= poses * 99, "{gripper}: under 99% collision-free: {r}");
            assert_eq!(far, 0, "{gripper}: poses more than 1 mm into the hand: {r}");
        }
    }
    // The checker does see collisions: the ideal jaws' poses (the fixed approach rule, no hand
    // checked) put a Panda into the box and the mug.
    let out = build_and_export(dir.path(), "generic", "0");
    let r = check(&py, &out, "panda");
    assert!(r["far"].as_u64().unwrap() > 0, "{r}");
    // Without a real hand the poses are written in the Franka frame, and say so.
    assert_eq!(r["gripper_types"], serde_json::json!(["panda"]), "{r}");
}

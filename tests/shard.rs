//! Array-job builds: four shards merged give the records of one build; merging is idempotent;
//! mismatched shards are refused.

use std::path::Path;

use crate::common::*;

const FAST: &[&str] = &["--grasps", "30", "--samples", "60", "--sdf-dim", "48"];

fn imported(dir: &Path, name: &str) -> std::path::PathBuf {
    let db = dir.join(name);
    assert!(run_dexnet(&db, &["init"]).status.success());
    let o = run_dexnet(&db, &["import", fixtures().join("meshes").to_str().unwrap(), "--json"]);
    assert_eq!(json(&o)["failed"], serde_json::json!([]));
    db
}

fn digest_and_generation(db: &Path) -> (String, u64) {
    let doc = json(&run_dexnet(db, &["check", "--digest", "--json"]));
    assert_eq!(doc["ok"], true, "{doc}");
    let show = json(&run_dexnet(db, &["ls", "--json"]));
    assert!(show["objects"].is_array());
    let s = dexnet::store::Store::open(db, dexnet::store::Access::Read).unwrap();
    (doc["digest"].as_str().unwrap().to_string(), s.read().unwrap().meta().unwrap().generation)
}

#[test]
fn four_shards_merged_equal_one_build() {
    let dir = tempfile::tempdir().unwrap();
    let single = imported(dir.path(), "single.redb");
    let mut args = vec!["build"];
    args.extend_from_slice(FAST);
    assert!(run_dexnet(&single, &args).status.success());

    let main = imported(dir.path(), "main.redb");
    let mut shards = Vec::new();
    for i in 0..4 {
        let out = dir.path().join(format!("s{i}.redb"));
        let spec = format!("{i}/4");
        let mut a = vec!["build", "--shard", &spec, "--shard-out", out.to_str().unwrap(), "--json"];
        a.extend_from_slice(FAST);
        let o = run_dexnet(&main, &a);
        assert!(o.status.success(), "{}", stderr(&o));
        shards.push(out);
    }
    // A shard holds only its share.
    let counts: Vec<usize> = shards
        .iter()
        .map(|s| json(&run_dexnet(s, &["ls", "--json"]))["objects"].as_array().unwrap().len())
        .collect();
    assert_eq!(counts.iter().sum::<usize>(), 13, "{counts:?}");
    assert!(counts.iter().all(|&c| c < 13), "{counts:?}");

    let shard_args: Vec<&str> = shards.iter().map(|p| p.to_str().unwrap()).collect();
    let mut m = vec!["merge", "--json"];
    m.extend_from_slice(&shard_args);
    let o = run_dexnet(&main, &m);
    assert!(o.status.success(), "{}", stderr(&o));
    let (d_main, g_main) = digest_and_generation(&main);
    let (d_single, _) = digest_and_generation(&single);
    assert_eq!(d_main, d_single, "a merged 4-shard build differs from a single build");

    // Merging again changes nothing, not even the generation.
    let o = run_dexnet(&main, &m);
    let doc = json(&o);
    for row in doc["merged"].as_array().unwrap() {
        assert_eq!((row["added"].as_u64(), row["updated"].as_u64()), (Some(0), Some(0)), "{doc}");
    }
    assert_eq!(digest_and_generation(&main), (d_main, g_main));

    // A shard built with other parameters is refused, with both parameter sets named.
    let odd = dir.path().join("odd.redb");
    let o = run_dexnet(
        &main,
        &[
            "build",
            "--shard",
            "1/4",
            "--shard-out",
            odd.to_str().unwrap(),
            "--grasps",
            "5",
            "--samples",
            "10",
            "--sdf-dim",
            "48",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run_dexnet(&main, &["merge", odd.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(err.contains("odd.redb") && err.contains("other parameters"), "{err}");
}

#[test]
fn the_scheduler_picks_the_share() {
    let dir = tempfile::tempdir().unwrap();
    let main = imported(dir.path(), "main.redb");
    let out = dir.path().join("slurm.redb");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_dexnet"))
        .args([
            "--db",
            main.to_str().unwrap(),
            "build",
            "--stages",
            "sdf",
            "--sdf-dim",
            "24",
            "--shard",
            "--shard-out",
            out.to_str().unwrap(),
        ])
        .env("SLURM_ARRAY_TASK_ID", "2")
        .env("SLURM_ARRAY_TASK_MIN", "1")
        .env("SLURM_ARRAY_TASK_COUNT", "3")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let s = dexnet::store::Store::open(&out, dexnet::store::Access::Read).unwrap();
    assert_eq!(s.read().unwrap().meta_str("shard").unwrap().as_deref(), Some("1/3"));
    let o = run_dexnet(&main, &["build", "--shard"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("SLURM_ARRAY_TASK_ID"), "{}", stderr(&o));
}

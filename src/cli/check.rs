//! `dexnet check`: verify the file's pages, every record and every cross-reference.

use std::path::Path;

use serde_json::json;

use crate::pipeline::check;
use crate::store::{Store, StoreError};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Also print a content digest of all records: equal digests mean identical data, however
    /// it was built (threads, shards, restarts).
    #[arg(long)]
    digest: bool,
    /// Print one JSON document.
    #[arg(long)]
    json: bool,
}

/// What `check --digest` hashes, as it tells the user.
const DIGEST_COVERS: &str = "BLAKE3 of every record: objects (without their write generation), meshes, SDF grids, grasps with their labels, features, embeddings, the PCA and the index's key list (not its HNSW links, which depend on thread timing), models; equal digests mean identical data however it was built. A release's digest covers less (see `dexnet release show`)";

pub fn run(db: &Path, args: &Args) -> anyhow::Result<i32> {
    // A file that cannot even be opened is reported as the one problem, in the same shape.
    let mut digest = None;
    let report = match Store::open_verified(db) {
        Ok(store) => {
            let r = store.read()?;
            if args.digest {
                digest = Some(r.digest()?);
            }
            check::run(&r)?
        }
        Err(e @ (StoreError::Missing { .. } | StoreError::Busy { .. })) => return Err(e.into()),
        Err(StoreError::Damaged { path, detail }) => check::CheckReport {
            problems: vec![format!("{} cannot be opened: {detail}", path.display())],
            ..Default::default()
        },
        Err(e) => {
            check::CheckReport { objects: 0, problems: vec![e.to_string()], ..Default::default() }
        }
    };
    if args.json {
        let stale: serde_json::Map<String, serde_json::Value> =
            report.stale.iter().map(|(s, n)| (s.to_string(), json!(n))).collect();
        let mut doc = json!({"ok": report.ok(), "objects": report.objects, "problems": report.problems, "stale": stale});
        if let Some(d) = &digest {
            doc["digest"] = json!(d);
            doc["digest_covers"] = json!(DIGEST_COVERS);
        }
        super::output::json(&doc)?;
    } else {
        let mut t = String::new();
        for p in &report.problems {
            t.push_str(&format!("problem: {p}\n"));
        }
        for (stage, n) in &report.stale {
            t.push_str(&format!("stale: {n} {stage} records were made with other parameters or inputs than the database's; `dexnet build` recomputes them\n"));
        }
        match report.other_schema {
            // Another version is not damage: say what it is, not "damaged".
            Some(v) => t.push_str(&format!(
                "not checked: schema {v}, this dexnet reads schema {}\n",
                crate::store::SCHEMA_VERSION
            )),
            None => t.push_str(&format!(
                "{}: {} objects, {} problems\n",
                if report.ok() { "ok" } else { "damaged" },
                report.objects,
                report.problems.len()
            )),
        }
        if let Some(d) = &digest {
            t.push_str(&format!("digest {d}\n  ({DIGEST_COVERS})\n"));
        }
        super::output::lines(&t)?;
    }
    Ok(if report.ok() { 0 } else { 1 })
}

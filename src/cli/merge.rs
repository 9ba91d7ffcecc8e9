//! `dexnet merge SHARD...`: fold shard databases built elsewhere into this one.

use std::path::{Path, PathBuf};

use serde_json::json;

use crate::pipeline::shard;
use crate::store::{Access, Store};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Shard files written by `dexnet build --shard I/N`.
    #[arg(required = true)]
    shards: Vec<PathBuf>,
    /// Print one JSON document.
    #[arg(long)]
    json: bool,
}

pub fn run(db: &Path, args: &Args) -> anyhow::Result<i32> {
    let target = Store::open(db, Access::Write)?;
    let mut rows = Vec::new();
    let mut text = String::new();
    let mut changed = false;
    for path in &args.shards {
        let shard = Store::open(path, Access::Read)?;
        let rep = shard::merge(&target, &shard, path)?;
        changed |= rep.added + rep.updated > 0;
        text.push_str(&format!(
            "{}: added {}, updated {}, unchanged {}\n",
            path.display(),
            rep.added,
            rep.updated,
            rep.unchanged
        ));
        rows.push(json!({"shard": path.display().to_string(), "added": rep.added, "updated": rep.updated, "unchanged": rep.unchanged}));
    }
    // Shards leave the PCA and the index to the merged database: one fit over every object, as
    // a single-machine build makes (merge all shards in one command to get exactly its records).
    let mut index = json!(null);
    if changed && target.read()?.meta_str(shard::SHARD_KEY)?.is_none() {
        let r = crate::pipeline::index::refresh_store(&target, false)?;
        text.push_str(&format!(
            "index: {} objects{}\n",
            r.indexed,
            if r.fitted { ", PCA fitted" } else { "" }
        ));
        index = json!({"indexed": r.indexed, "fitted": r.fitted});
    }
    if args.json {
        super::output::json(&json!({ "merged": rows, "index": index }))?;
    } else {
        super::output::lines(&text)?;
    }
    Ok(0)
}

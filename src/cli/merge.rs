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
    for path in &args.shards {
        let shard = Store::open(path, Access::Read)?;
        let rep = shard::merge(&target, &shard, path)?;
        text.push_str(&format!(
            "{}: added {}, updated {}, unchanged {}\n",
            path.display(),
            rep.added,
            rep.updated,
            rep.unchanged
        ));
        rows.push(json!({"shard": path.display().to_string(), "added": rep.added, "updated": rep.updated, "unchanged": rep.unchanged}));
    }
    if args.json {
        super::output::json(&json!({ "merged": rows }))?;
    } else {
        super::output::lines(&text)?;
    }
    Ok(0)
}

//! `dexnet rm KEY...`: remove objects and everything derived from them (releases keep theirs).

use std::path::Path;

use serde_json::json;

use crate::store::{Access, Store};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Object keys.
    #[arg(required = true)]
    keys: Vec<String>,
    #[arg(long)]
    json: bool,
}

pub fn run(db: &Path, args: &Args) -> anyhow::Result<i32> {
    let store = Store::open(db, Access::Write)?;
    let mut tx = store.write()?;
    let mut missing = Vec::new();
    let mut removed = Vec::new();
    for k in &args.keys {
        if tx.remove_object(k)? {
            removed.push(k.clone());
        } else {
            missing.push(k.clone());
        }
    }
    if !missing.is_empty() {
        // Nothing is removed unless every key exists, so a typo cannot half-apply.
        anyhow::bail!("no object {} in {}; nothing was removed", missing.join(", "), db.display());
    }
    // The index must not name removed objects: it is refreshed in the same transaction.
    if tx.similarity()?.is_some() {
        let model = crate::pipeline::embed::ModelSource::of_database(&store.read()?)?;
        crate::pipeline::index::refresh(&mut tx, &model, false)?;
    }
    tx.commit()?;
    if args.json {
        super::output::json(&json!({ "removed": removed }))?;
    } else {
        super::output::lines(&format!("removed {}\n", removed.join(", ")))?;
    }
    Ok(0)
}

//! `dexnet compact`: give the pages freed by `rm`, replaced objects and rebuilds back to the
//! file system. Redb reuses freed pages for new records but does not shrink the file by itself.

use std::path::Path;

use serde_json::json;

use crate::store::{Access, Store};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Print one JSON document.
    #[arg(long)]
    json: bool,
}

pub fn run(db: &Path, args: &Args) -> anyhow::Result<i32> {
    let before = std::fs::metadata(db).map(|m| m.len()).unwrap_or(0);
    let mut store = Store::open(db, Access::Write)?;
    store.compact()?;
    drop(store);
    let after = std::fs::metadata(db).map(|m| m.len()).unwrap_or(0);
    if args.json {
        super::output::json(
            &json!({"db": db.display().to_string(), "bytes_before": before, "bytes_after": after}),
        )?;
    } else {
        super::output::lines(&format!(
            "{}: {:.1} MB -> {:.1} MB ({:.1} MB given back)\n",
            db.display(),
            before as f64 / 1e6,
            after as f64 / 1e6,
            before.saturating_sub(after) as f64 / 1e6
        ))?;
    }
    Ok(0)
}

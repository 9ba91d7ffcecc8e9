//! `dexnet rm KEY...`: remove objects and everything derived from them (releases keep theirs).

use std::path::Path;

use serde_json::json;

use crate::pipeline::remove;
use crate::store::{Access, Store};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Object keys or globs (`'psb/*'`; quote them so the shell leaves them alone).
    #[arg(required = true, value_name = "KEY|GLOB")]
    keys: Vec<String>,
    /// Print one JSON document.
    #[arg(long)]
    json: bool,
}

pub fn run(db: &Path, args: &Args) -> anyhow::Result<i32> {
    let store = Store::open(db, Access::Write)?;
    let removed = remove::remove(&store, &args.keys)?;
    if args.json {
        super::output::json(&json!({ "removed": removed }))?;
    } else {
        super::output::lines(&format!(
            "removed {} object{}: {}\n`dexnet compact` gives the space back to the disk\n",
            removed.len(),
            if removed.len() == 1 { "" } else { "s" },
            removed.join(", ")
        ))?;
    }
    Ok(0)
}

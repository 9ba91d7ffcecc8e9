//! `dexnet rm KEY...`: remove objects and everything derived from them (releases keep theirs).

use std::path::Path;

use serde_json::json;

use crate::pipeline::remove;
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
    let removed = remove::remove(&store, &args.keys)?;
    if args.json {
        super::output::json(&json!({ "removed": removed }))?;
    } else {
        super::output::lines(&format!("removed {}\n", removed.join(", ")))?;
    }
    Ok(0)
}

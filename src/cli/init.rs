//! `dexnet init`: create an empty database.

use std::path::Path;

use crate::store::Store;

#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(db: &Path, _args: &Args) -> anyhow::Result<i32> {
    Store::create(db)?;
    super::output::lines(&format!("created an empty database at {}\n", db.display()))?;
    Ok(0)
}

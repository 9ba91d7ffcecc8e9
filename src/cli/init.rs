//! `dexnet init`: create an empty database.

use std::path::Path;

use crate::store::Store;

#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(db: &Path, _args: &Args) -> anyhow::Result<i32> {
    let parent = db.parent().filter(|p| !p.as_os_str().is_empty());
    if let Some(dir) = parent
        && !dir.is_dir()
    {
        anyhow::bail!(
            "cannot create {}: the folder {} does not exist (create it first, e.g. `mkdir -p {}`)",
            db.display(),
            dir.display(),
            dir.display()
        );
    }
    Store::create(db)?;
    super::output::lines(&format!("created an empty database at {}\n", db.display()))?;
    Ok(0)
}

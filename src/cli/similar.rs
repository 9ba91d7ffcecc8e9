//! `dexnet similar KEY | --mesh FILE [-k 10] [--json]`: the nearest stored objects by shape
//! embedding, nearest first, never the query itself. `--mesh` embeds a file with the database's
//! model and PCA without changing the database.

use std::path::{Path, PathBuf};

use anyhow::bail;

use crate::pipeline::similar::{self, Query};
use crate::store::{Access, Store};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// A stored object's key.
    #[arg(required_unless_present = "mesh", conflicts_with = "mesh")]
    key: Option<String>,
    /// A mesh file to embed instead (not added to the database).
    #[arg(long, value_name = "FILE")]
    mesh: Option<PathBuf>,
    /// With --mesh: the file is a metric scan, keep its scale (as `import --scanned`).
    #[arg(long, requires = "mesh")]
    scanned: bool,
    /// How many neighbours.
    #[arg(short = 'k', long, default_value_t = 10)]
    k: usize,
    /// Print one JSON document.
    #[arg(long)]
    json: bool,
}

pub fn run(db: &Path, args: &Args) -> anyhow::Result<i32> {
    if args.k == 0 {
        bail!("-k must be at least 1");
    }
    let store = Store::open(db, Access::Read)?;
    let r = store.read()?;
    let query = match (&args.key, &args.mesh) {
        (Some(key), _) => Query::Key(key),
        (None, Some(path)) => Query::File { path, scanned: args.scanned },
        (None, None) => unreachable!("clap requires KEY or --mesh"),
    };
    let res = similar::similar(&r, &db.display().to_string(), query, args.k)?;
    if args.json {
        super::output::json(&res.document())?;
    } else {
        let mut t = format!(
            "nearest to {} (distance: Euclidean, between 100-d shape embeddings of rendered depth views by model {}; 0 is the same shape, smaller is more alike)\n{:>4}  {:<40} {:<16} {}\n",
            res.query, res.model.0, "rank", "key", "category", "distance"
        );
        for (i, n) in res.neighbors.iter().enumerate() {
            t.push_str(&format!(
                "{:>4}  {:<40} {:<16} {:.4}\n",
                i + 1,
                n.key,
                n.category.as_deref().unwrap_or("-"),
                n.distance
            ));
        }
        super::output::lines(&t)?;
    }
    Ok(0)
}

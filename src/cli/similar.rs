//! `dexnet similar KEY | --mesh FILE [-k 10] [--json]`: the nearest stored objects by shape
//! embedding, nearest first, never the query itself. `--mesh` embeds a file with the database's
//! model and PCA without changing the database.

use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow, bail};
use serde_json::json;

use crate::embed::Embedder;
use crate::pipeline::embed::ModelSource;
use crate::pipeline::index::{QueryError, Similarity};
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
    let dbs = db.display().to_string();
    let sim = Similarity::load(&r, &dbs)?;
    let (query, vector, exclude) = match (&args.key, &args.mesh) {
        (Some(key), _) => {
            if r.object(key)?.is_none() {
                return Err(QueryError::NoObject { key: key.clone(), db: dbs }.into());
            }
            let v = sim
                .embedding_of(key)
                .ok_or_else(|| QueryError::NotIndexed { key: key.clone() })?
                .to_vec();
            (key.clone(), v, Some(key.as_str()))
        }
        (None, Some(path)) => {
            let mesh = super::meshfile::canonical_mesh(path, args.scanned)?;
            let source = ModelSource::of_database(&r)?;
            if source.id != sim.record.model_id {
                bail!(
                    "the similarity index of {dbs} was made with model {}, but the database's model is now {}: run `dexnet build`",
                    sim.record.model_id,
                    source.id
                );
            }
            let mut embedder = Embedder::new(source.open()?);
            let pooled = embedder
                .pooled_features(&mesh)
                .with_context(|| format!("cannot embed {}", path.display()))?;
            let v = sim
                .pca
                .project(&pooled)
                .map_err(|e| anyhow!("cannot project {}: {e}", path.display()))?;
            (path.display().to_string(), v, None)
        }
        (None, None) => unreachable!("clap requires KEY or --mesh"),
    };
    let neighbors = sim.nearest(&r, &vector, args.k, exclude)?;
    if args.json {
        let rows: Vec<_> = neighbors
            .iter()
            .map(|n| json!({"key": n.key, "category": n.category, "distance": n.distance}))
            .collect();
        super::output::json(&json!({"query": query, "neighbors": rows}))?;
    } else {
        let mut t = format!("nearest to {query}:\n");
        for (i, n) in neighbors.iter().enumerate() {
            t.push_str(&format!(
                "{:>3}  {:<40} {:<16} {:.4}\n",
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

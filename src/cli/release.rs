//! `dexnet release create|list|show`: named, frozen versions of the dataset whose exports never
//! change.

use std::path::Path;

use anyhow::anyhow;
use serde_json::json;

use crate::records::{self, v1};
use crate::store::{Access, ReadTx, Store};

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    action: Action,
}

#[derive(clap::Subcommand, Debug)]
enum Action {
    /// Freeze the current dataset as release NAME.
    Create {
        name: String,
        /// A note stored with the release.
        #[arg(long)]
        note: Option<String>,
        /// Also freeze the SDF grids (4 MB per object at 100^3), so `export --sdf` works on it.
        #[arg(long)]
        with_sdf: bool,
        #[arg(long)]
        json: bool,
    },
    /// List the releases.
    List {
        #[arg(long)]
        json: bool,
    },
    /// One release's generation, counts and digest.
    Show {
        name: String,
        #[arg(long)]
        json: bool,
    },
}

/// Counts of grasps and labelled grasps in a release.
fn summary(r: &ReadTx, rel: &v1::ReleaseRecord) -> anyhow::Result<serde_json::Value> {
    let (mut grasps, mut labelled) = (0usize, 0usize);
    for e in &rel.objects {
        if let Some(h) = &e.grasps {
            let set: v1::GraspSetRecord = records::from_bytes(&r.blob(h)?)?;
            grasps += set.grasps.len();
            labelled += set.quality.as_ref().map_or(0, |q| q.labels.len());
        }
    }
    Ok(json!({
        "name": rel.name,
        "note": rel.note,
        "generation": rel.generation,
        "tool_version": rel.tool_version,
        "created_unix": rel.created_unix,
        "with_sdf": rel.with_sdf,
        "objects": rel.objects.len(),
        "grasps": grasps,
        "labelled_grasps": labelled,
        "digest": blake3::Hash::from(rel.digest).to_hex().to_string(),
    }))
}

fn print(doc: &serde_json::Value, json_out: bool) -> anyhow::Result<()> {
    if json_out {
        return super::output::json(doc);
    }
    super::output::lines(&format!(
        "{}  generation {}  {} objects  {} grasps ({} labelled){}  digest {}{}\n",
        doc["name"].as_str().unwrap_or(""),
        doc["generation"],
        doc["objects"],
        doc["grasps"],
        doc["labelled_grasps"],
        if doc["with_sdf"] == true { "  with sdf" } else { "" },
        &doc["digest"].as_str().unwrap_or("")[..16.min(doc["digest"].as_str().unwrap_or("").len())],
        doc["note"].as_str().map(|n| format!("  {n}")).unwrap_or_default()
    ))
}

pub fn run(db: &Path, args: &Args) -> anyhow::Result<i32> {
    match &args.action {
        Action::Create { name, note, with_sdf, json: j } => {
            let store = Store::open(db, Access::Write)?;
            let snapshot = store.read()?;
            let now = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0);
            let mut tx = store.write()?;
            let rel = tx.create_release(&snapshot, name, note.as_deref(), *with_sdf, now)?;
            tx.commit()?;
            store.sync()?;
            let r = store.read()?;
            print(&summary(&r, &rel)?, *j)?;
        }
        Action::List { json: j } => {
            let store = Store::open(db, Access::Read)?;
            let r = store.read()?;
            let docs = r
                .releases()?
                .iter()
                .map(|rel| summary(&r, rel))
                .collect::<anyhow::Result<Vec<_>>>()?;
            if *j {
                super::output::json(&json!({ "releases": docs }))?;
            } else {
                for d in &docs {
                    print(d, false)?;
                }
                if docs.is_empty() {
                    super::output::lines("no releases; `dexnet release create NAME` makes one\n")?;
                }
            }
        }
        Action::Show { name, json: j } => {
            let store = Store::open(db, Access::Read)?;
            let r = store.read()?;
            let rel = r.release(name)?.ok_or_else(|| {
                anyhow!("no release {name:?} in {}; `dexnet release list` lists them", db.display())
            })?;
            print(&summary(&r, &rel)?, *j)?;
        }
    }
    Ok(0)
}

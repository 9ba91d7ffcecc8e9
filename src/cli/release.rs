//! `dexnet release create|list|show`: named, frozen versions of the dataset whose exports never
//! change.

use std::path::Path;

use anyhow::anyhow;
use serde_json::json;

use crate::pipeline::release;
use crate::store::{Access, Store};

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    action: Action,
}

#[derive(clap::Subcommand, Debug)]
enum Action {
    /// Freeze the current dataset as release NAME.
    Create {
        /// The release's name (no '/'); taken once, never changed.
        name: String,
        /// A note stored with the release.
        #[arg(long)]
        note: Option<String>,
        /// Also freeze the SDF grids (4 MB per object at 100^3), so `export --sdf` works on it.
        #[arg(long)]
        with_sdf: bool,
        /// Print one JSON document.
        #[arg(long)]
        json: bool,
    },
    /// List the releases.
    List {
        /// Print one JSON document.
        #[arg(long)]
        json: bool,
    },
    /// One release's generation, counts and digest.
    Show {
        /// The release's name (`dexnet release list` lists them).
        name: String,
        /// Print one JSON document.
        #[arg(long)]
        json: bool,
    },
}

fn print(doc: &serde_json::Value, json_out: bool) -> anyhow::Result<()> {
    if json_out {
        return super::output::json(doc);
    }
    let covers = doc["digest_covers"].as_str().unwrap_or("");
    super::output::lines(&format!(
        "{}  generation {}  {} objects  {} grasps ({} labelled){}  digest {}{}\n  (digest: {covers})\n",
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
            let rel = release::create(&store, name, note.as_deref(), *with_sdf)?;
            print(&serde_json::to_value(rel)?, *j)?;
        }
        Action::List { json: j } => {
            let store = Store::open(db, Access::Read)?;
            let docs = release::list(&store.read()?)?;
            if *j {
                super::output::json(&json!({ "releases": docs }))?;
            } else {
                for d in &docs {
                    print(&serde_json::to_value(d)?, false)?;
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
            print(&serde_json::to_value(release::summary(&r, &rel)?)?, *j)?;
        }
    }
    Ok(0)
}

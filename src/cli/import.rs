//! `dexnet import PATH...`: bring mesh files and dataset folders into the database.

use std::path::{Path, PathBuf};

use serde_json::json;

use crate::pipeline::discover::{DiscoverOptions, Layout};
use crate::pipeline::import::{self, ImportOptions};
use crate::store::{Access, Store};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Mesh files or folders.
    #[arg(required = true)]
    paths: Vec<PathBuf>,
    /// How folder contents map to keys and categories.
    #[arg(long, value_enum, default_value_t = LayoutArg::Auto)]
    layout: LayoutArg,
    /// A PSB-format class file giving categories (PSB and SHREC layouts).
    #[arg(long, value_name = "FILE.cla")]
    classes: Option<PathBuf>,
    /// Category for every imported object.
    #[arg(long)]
    category: Option<String>,
    /// The meshes are metric scans: keep their scale.
    #[arg(long)]
    scanned: bool,
    /// Replace objects whose key exists with different content.
    #[arg(long)]
    replace: bool,
    /// Print one JSON document.
    #[arg(long)]
    json: bool,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
enum LayoutArg {
    Auto,
    Flat,
    Psb,
    Shrec,
    Modelnet,
    Ycb,
}

impl From<LayoutArg> for Layout {
    fn from(l: LayoutArg) -> Layout {
        match l {
            LayoutArg::Auto => Layout::Auto,
            LayoutArg::Flat => Layout::Flat,
            LayoutArg::Psb => Layout::Psb,
            LayoutArg::Shrec => Layout::Shrec,
            LayoutArg::Modelnet => Layout::Modelnet,
            LayoutArg::Ycb => Layout::Ycb,
        }
    }
}

pub fn run(db: &Path, args: &Args) -> anyhow::Result<i32> {
    let store = Store::open(db, Access::Write)?;
    let opts = ImportOptions {
        layout: args.layout.into(),
        discover: DiscoverOptions {
            classes: args.classes.clone(),
            category: args.category.clone(),
            scanned: args.scanned,
        },
        replace: args.replace,
    };
    let bar = super::progress::Bar::new(args.json);
    let report = import::run(&store, &args.paths, &opts, &bar)?;
    if args.json {
        let failed: Vec<_> = report
            .failed
            .iter()
            .map(|r| json!({"path": r.path.display().to_string(), "error": r.error}))
            .collect();
        super::output::json(&json!({
            "imported": report.imported.len(),
            "unchanged": report.unchanged.len(),
            "failed": failed,
        }))?;
    } else {
        for r in &report.failed {
            eprintln!("dexnet: skipped {}: {}", r.path.display(), r.error);
        }
        super::output::lines(&format!(
            "imported {}, unchanged {}, failed {}\n",
            report.imported.len(),
            report.unchanged.len(),
            report.failed.len()
        ))?;
    }
    Ok(if report.failed.is_empty() { 0 } else { 1 })
}

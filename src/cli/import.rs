//! `dexnet import PATH...`: bring mesh files and dataset folders into the database.

use std::path::{Path, PathBuf};

use serde_json::json;

use crate::pipeline::discover::{DiscoverOptions, Layout};
use crate::pipeline::import::{self, ImportOptions};
use crate::store::{Access, Store};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Mesh files, URDF files or folders.
    #[arg(required_unless_present = "manifest")]
    paths: Vec<PathBuf>,
    /// How folder contents map to keys and categories.
    #[arg(long, value_enum, default_value_t = LayoutArg::Auto)]
    layout: LayoutArg,
    /// A table of the files to import, with keys and categories (`--layout manifest`): tab- or
    /// comma-separated with a header; a `file` (or `path`) column relative to the table, and
    /// optional `key`, `category`, `scanned`, `dataset` columns.
    #[arg(long, value_name = "FILE.tsv")]
    manifest: Option<PathBuf>,
    /// A PSB-format class file giving categories (PSB and SHREC layouts).
    #[arg(long, value_name = "FILE.cla")]
    classes: Option<PathBuf>,
    /// Category for every imported object; re-importing an unchanged file with another
    /// category changes the stored one (nothing is recomputed).
    #[arg(long)]
    category: Option<String>,
    /// The meshes are metric scans: keep their scale (otherwise they are rescaled to fit the
    /// gripper).
    #[arg(long)]
    scanned: bool,
    /// Replace objects whose key exists with different content, or re-import an unchanged file
    /// with another --scanned (its stages are recomputed).
    #[arg(long)]
    replace: bool,
    /// Leave out files whose bytes are already stored under another key (they are reported as
    /// duplicates either way).
    #[arg(long)]
    skip_duplicates: bool,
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
    Urdf,
    Manifest,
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
            LayoutArg::Urdf => Layout::Urdf,
            LayoutArg::Manifest => Layout::Manifest,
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
            manifest: args.manifest.clone(),
        },
        replace: args.replace,
        skip_duplicates: args.skip_duplicates,
    };
    let bar = super::progress::Bar::new(args.json);
    let report = import::run(&store, &args.paths, &opts, &bar)?;
    let skipped: usize = report.skipped.values().sum();
    if args.json {
        let failed: Vec<_> = report
            .failed
            .iter()
            .map(|r| json!({"path": r.path.display().to_string(), "error": r.error}))
            .collect();
        let duplicates: Vec<_> = report
            .duplicates
            .iter()
            .map(
                |(p, k, of)| json!({"path": p.display().to_string(), "key": k, "duplicate_of": of}),
            )
            .collect();
        let relabelled: Vec<_> = report
            .relabelled
            .iter()
            .map(|(k, old, new)| json!({"key": k, "from": old, "to": new}))
            .collect();
        super::output::json(&json!({
            "imported": report.imported.len(),
            "unchanged": report.unchanged.len(),
            "keys": report.imported,
            "unchanged_keys": report.unchanged,
            "relabelled": relabelled,
            "duplicates": duplicates,
            "skipped_non_mesh": report.skipped,
            "failed": failed,
        }))?;
    } else {
        for r in &report.failed {
            eprintln!("dexnet: skipped {}: {}", r.path.display(), r.error);
        }
        let mut t = String::new();
        let shown = 20;
        for k in report.imported.iter().take(shown) {
            t.push_str(&format!("imported {k}\n"));
        }
        if report.imported.len() > shown {
            t.push_str(&format!(
                "... and {} more (`dexnet ls` lists them all)\n",
                report.imported.len() - shown
            ));
        }
        for (k, old, new) in &report.relabelled {
            t.push_str(&format!("{k}: category {} -> {new}\n", old.as_deref().unwrap_or("-")));
        }
        for (p, k, of) in &report.duplicates {
            t.push_str(&format!(
                "{} ({k}) has the same bytes as {of}{}\n",
                p.display(),
                if args.skip_duplicates {
                    ": left out"
                } else {
                    " (imported; --skip-duplicates leaves such files out)"
                }
            ));
        }
        t.push_str(&format!(
            "imported {}, unchanged {}, relabelled {}, duplicates {}, failed {}",
            report.imported.len(),
            report.unchanged.len(),
            report.relabelled.len(),
            report.duplicates.len(),
            report.failed.len()
        ));
        if skipped > 0 {
            let kinds: Vec<String> = report
                .skipped
                .iter()
                .map(|(e, n)| {
                    if e.is_empty() {
                        format!("{n} without extension")
                    } else {
                        format!("{n} .{e}")
                    }
                })
                .collect();
            t.push_str(&format!("; skipped {skipped} non-mesh files ({})", kinds.join(", ")));
        }
        t.push('\n');
        super::output::lines(&t)?;
    }
    Ok(if report.failed.is_empty() { 0 } else { 1 })
}

//! `dexnet ls`: one line (or one JSON object) per stored object.

use std::path::Path;

use serde_json::json;

use crate::store::{Access, Store};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Print one JSON document.
    #[arg(long)]
    json: bool,
}

pub fn run(db: &Path, args: &Args) -> anyhow::Result<i32> {
    let store = Store::open(db, Access::Read)?;
    let r = store.read()?;
    let objects = r.objects()?;
    if args.json {
        let mut list = Vec::with_capacity(objects.len());
        for o in &objects {
            list.push(json!({
                "key": o.key,
                "dataset": o.dataset,
                "category": o.category,
                "vertices": o.stats.vertices,
                "faces": o.stats.faces,
                "watertight": o.stats.watertight,
                "stages": r.stages(&o.key)?,
            }));
        }
        super::output::json(&json!({ "objects": list }))?;
        return Ok(0);
    }
    let width = objects.iter().map(|o| o.key.len()).max().unwrap_or(3).max(3);
    let mut text = format!(
        "{:<width$}  {:<12}  {:>8}  {:>8}  {:<10}  {}\n",
        "key", "category", "vertices", "faces", "watertight", "stages"
    );
    for o in &objects {
        text.push_str(&format!(
            "{:<width$}  {:<12}  {:>8}  {:>8}  {:<10}  {}\n",
            o.key,
            o.category.as_deref().unwrap_or("-"),
            o.stats.vertices,
            o.stats.faces,
            if o.stats.watertight { "yes" } else { "no" },
            r.stages(&o.key)?.join(",")
        ));
    }
    text.push_str(&format!("{} objects\n", objects.len()));
    super::output::lines(&text)?;
    Ok(0)
}

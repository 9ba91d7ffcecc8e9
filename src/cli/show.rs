//! `dexnet show KEY`: one object's metadata, preprocessing and stages.

use std::path::Path;

use anyhow::anyhow;
use serde_json::json;

use super::output::vec3;
use crate::store::{Access, Store};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The object's key, e.g. `kit/CeylonTea`.
    key: String,
    /// Print one JSON document.
    #[arg(long)]
    json: bool,
}

pub fn run(db: &Path, args: &Args) -> anyhow::Result<i32> {
    let store = Store::open(db, Access::Read)?;
    let r = store.read()?;
    let o = r
        .object(&args.key)?
        .ok_or_else(|| anyhow!("no object {:?} in {}; `dexnet ls` lists the keys", args.key, db.display()))?;
    let stages = r.stages(&o.key)?;
    let s = &o.stats;
    let doc = json!({
        "key": o.key,
        "dataset": o.dataset,
        "category": o.category,
        "split": o.split,
        "scanned": o.scanned,
        "source": o.source_path,
        "format": o.source_format,
        "content_hash": o.content_hash.iter().map(|b| format!("{b:02x}")).collect::<String>(),
        "generation": o.generation,
        "vertices": s.vertices,
        "faces": s.faces,
        "watertight": s.watertight,
        "stages": stages,
        "bbox": {"min": vec3(&s.bbox_min), "max": vec3(&s.bbox_max)},
        "area": s.area,
        "volume": s.volume,
        "scale": o.scale,
        "obj_from_file": o.obj_from_file.chunks(4).map(|r| r.to_vec()).collect::<Vec<_>>(),
        "preprocessing": {
            "source_vertices": s.source_vertices,
            "source_faces": s.source_faces,
            "degenerate_faces": s.degenerate_faces,
            "merged_vertices": s.merged_vertices,
            "unreferenced_vertices": s.unreferenced_vertices,
            "flipped_orientation": s.flipped_orientation,
        },
    });
    if args.json {
        super::output::json(&doc)?;
        return Ok(0);
    }
    let e = [s.bbox_max[0] - s.bbox_min[0], s.bbox_max[1] - s.bbox_min[1], s.bbox_max[2] - s.bbox_min[2]];
    let mut t = String::new();
    t.push_str(&format!("{}\n", o.key));
    t.push_str(&format!("  dataset     {}\n", o.dataset));
    t.push_str(&format!("  category    {}\n", o.category.as_deref().unwrap_or("-")));
    if let Some(split) = &o.split {
        t.push_str(&format!("  split       {split}\n"));
    }
    t.push_str(&format!("  source      {} ({}{})\n", o.source_path, o.source_format, if o.scanned { ", scanned" } else { "" }));
    t.push_str(&format!(
        "  mesh        {} vertices, {} faces, {}\n",
        s.vertices,
        s.faces,
        if s.watertight { "watertight" } else { "open" }
    ));
    t.push_str(&format!("  size        {:.4} x {:.4} x {:.4} m (scale {:.6})\n", e[0], e[1], e[2], o.scale));
    t.push_str(&format!("  area        {:.6} m^2\n", s.area));
    if let Some(v) = s.volume {
        t.push_str(&format!("  volume      {v:.3e} m^3\n"));
    }
    t.push_str(&format!(
        "  cleaned     {} degenerate faces, {} merged and {} unused vertices{}\n",
        s.degenerate_faces,
        s.merged_vertices,
        s.unreferenced_vertices,
        if s.flipped_orientation { ", faces reversed" } else { "" }
    ));
    t.push_str(&format!("  stages      {}\n", stages.join(", ")));
    super::output::lines(&t)?;
    Ok(0)
}

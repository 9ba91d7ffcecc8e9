//! `dexnet show KEY`: one object's metadata, preprocessing and stages.

use std::path::Path;
use std::sync::Arc;

use serde_json::json;

use super::output::vec3;
use crate::pipeline::snapshot::Snapshot;
use crate::records::v2::{ApproachSetRecord, approach_grasps_hash};
use crate::store::{Access, Store};

/// Grasps best first: by P_F, then epsilon, then id; in sampling order before labelling. With
/// `approaches` (current for this grasp set) each grasp also says how many approach angles are
/// free and whether it fits the gripper's opening.
fn ranked_grasps(
    set: &crate::records::v1::GraspSetRecord,
    approaches: Option<&ApproachSetRecord>,
) -> Vec<serde_json::Value> {
    let mut idx: Vec<usize> = (0..set.grasps.len()).collect();
    if let Some(q) = &set.quality {
        idx.sort_by(|&a, &b| {
            let (qa, qb) = (&q.labels[a], &q.labels[b]);
            qb.pf.total_cmp(&qa.pf).then(qb.epsilon.total_cmp(&qa.epsilon)).then(a.cmp(&b))
        });
    }
    idx.iter()
        .map(|&i| {
            let g = &set.grasps[i];
            let q = set.quality.as_ref().and_then(|q| q.labels.get(i));
            let mut doc = json!({
                "id": g.id,
                "center": vec3(&g.center),
                "axis": vec3(&g.axis),
                "width": g.width,
                "pf": q.map(|q| q.pf),
                "epsilon": q.map(|q| q.epsilon),
            });
            if let Some(a) = approaches.and_then(|a| a.approaches.get(i)) {
                doc["free_approaches"] = json!(a.free.count_ones());
                doc["fits"] = json!(a.fits);
            }
            doc
        })
        .collect()
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The object's key, e.g. `kit/CeylonTea`.
    key: String,
    /// How many of the best grasps to list.
    #[arg(long, default_value_t = 5)]
    top: usize,
    /// Print one JSON document.
    #[arg(long)]
    json: bool,
}

pub fn run(db: &Path, args: &Args) -> anyhow::Result<i32> {
    let store = Store::open(db, Access::Read)?;
    let snap = Snapshot::begin(Arc::new(store), &db.display().to_string(), None)?;
    let r = snap.read_tx();
    let o = r.require_object(&args.key)?;
    let stages = r.stages(&o.key)?;
    let s = &o.stats;
    let sdfs = r.sdfs()?;
    let sdf = match sdfs.get(&o.key)? {
        Some(g) => {
            let rec = g.record()?;
            Some(json!({
                "dim": rec.params.dim.to_native(),
                "padding": rec.params.padding.to_native(),
                "voxel_size": rec.voxel_size.to_native(),
                "origin": rec.origin.iter().map(|c| c.to_native()).collect::<Vec<_>>(),
                "bytes": g.len_bytes(),
                "current": rec.content_hash == o.content_hash,
            }))
        }
        None => None,
    };
    let set = r.grasps(&o.key)?;
    // Approaches count only while they describe these very grasps.
    let approaches = match &set {
        Some(set) => r.approaches(&o.key)?.filter(|a| {
            a.approaches.len() == set.grasps.len()
                && a.grasps_hash == approach_grasps_hash(&set.grasps)
        }),
        None => None,
    };
    let ranked = set.as_ref().map(|s| ranked_grasps(s, approaches.as_ref())).unwrap_or_default();
    let best_pf = ranked.first().and_then(|g| g["pf"].as_f64());
    // The document the Python package and the viewer give, plus what only `show` adds: the
    // grid's stored size and currency, and the ranked grasps.
    let mut doc = snap.document(&o.key)?;
    doc["sdf"] = json!(sdf);
    doc["best_pf"] = json!(best_pf);
    doc["grasps"] = json!(ranked.iter().take(args.top).collect::<Vec<_>>());
    if args.json {
        super::output::json(&doc)?;
        return Ok(0);
    }
    let e = [
        s.bbox_max[0] - s.bbox_min[0],
        s.bbox_max[1] - s.bbox_min[1],
        s.bbox_max[2] - s.bbox_min[2],
    ];
    let mut t = String::new();
    t.push_str(&format!("{}\n", o.key));
    t.push_str(&format!("  dataset     {}\n", o.dataset));
    t.push_str(&format!("  category    {}\n", o.category.as_deref().unwrap_or("-")));
    if let Some(split) = &o.split {
        t.push_str(&format!("  split       {split}\n"));
    }
    t.push_str(&format!(
        "  source      {} ({}{})\n",
        o.source_path,
        o.source_format,
        if o.scanned { ", scanned" } else { "" }
    ));
    t.push_str(&format!(
        "  mesh        {} vertices, {} faces, {}\n",
        s.vertices,
        s.faces,
        if s.watertight { "watertight" } else { "open" }
    ));
    t.push_str(&format!(
        "  size        {:.4} x {:.4} x {:.4} m (scale {:.6})\n",
        e[0], e[1], e[2], o.scale
    ));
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
    if let Some(sdf) = &doc["sdf"].as_object() {
        t.push_str(&format!(
            "  sdf         {}^3, padding {}, voxel {:.3} mm, {:.1} MB\n",
            sdf["dim"],
            sdf["padding"],
            sdf["voxel_size"].as_f64().unwrap_or(0.0) * 1e3,
            sdf["bytes"].as_f64().unwrap_or(0.0) / 1e6
        ));
    }
    if let Some(set) = &set {
        t.push_str(&format!(
            "  grasps      {} of {} wanted",
            set.grasps.len(),
            set.params.num_grasps
        ));
        if let Some(why) = &set.shortfall {
            t.push_str(&format!(" ({why})"));
        }
        t.push('\n');
        if let Some(pf) = best_pf {
            t.push_str(&format!("  best P_F    {pf:.3}\n"));
        }
        if let Some(a) = &approaches {
            let free = a.approaches.iter().filter(|x| x.free != 0).count();
            t.push_str(&format!(
                "  gripper     {}: {free} of {} grasps with a free approach ({} angles each)\n",
                a.params.gripper,
                a.approaches.len(),
                a.params.angles
            ));
        }
        if !ranked.is_empty() {
            t.push_str(
                "  (grasps in dexnet's canonical frame, metres; `show --json` gives obj_from_file, \
                 p_canonical = obj_from_file p_file, and `plan KEY` prints them in the file's frame)\n",
            );
        }
        for g in ranked.iter().take(args.top) {
            let f = |v: &serde_json::Value| {
                v.as_array()
                    .map(|a| {
                        a.iter()
                            .map(|x| format!("{:+.4}", x.as_f64().unwrap_or(0.0)))
                            .collect::<Vec<_>>()
                            .join(" ")
                    })
                    .unwrap_or_default()
            };
            let free = match (g["free_approaches"].as_u64(), &approaches) {
                (Some(_), _) if g["fits"] == false => " too wide for the gripper".to_string(),
                (Some(n), Some(a)) => format!(" free approaches {n}/{}", a.params.angles),
                _ => String::new(),
            };
            t.push_str(&format!(
                "    #{:<4} center [{}] axis [{}] width {:.4} m{}{free}\n",
                g["id"],
                f(&g["center"]),
                f(&g["axis"]),
                g["width"].as_f64().unwrap_or(0.0),
                match g["pf"].as_f64() {
                    Some(pf) =>
                        format!(" P_F {pf:.3} eps {:.4}", g["epsilon"].as_f64().unwrap_or(0.0)),
                    None => String::new(),
                }
            ));
        }
    }
    super::output::lines(&t)?;
    Ok(0)
}

//! `dexnet render KEY --out FILE.png [--grasps N]`: a picture of the object with its best grasps
//! (by stored P_F), each drawn as two finger pads to scale at its contacts and coloured by P_F on
//! a fixed 0 (red) to 1 (green) scale with a legend, hidden parts dashed, from the view that
//! shows the most of the object and its grasps unless --azimuth/--elevation say otherwise.

use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow, bail};
use serde_json::json;

use crate::store::{Access, Store};
use crate::viz::picture::{GraspMark, PictureOptions, render_picture};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The object's key.
    key: String,
    /// The PNG file to write.
    #[arg(long)]
    out: PathBuf,
    /// How many of the best grasps to draw (0: the object alone, also before a build).
    #[arg(long, default_value_t = 10)]
    grasps: usize,
    /// Image width in pixels.
    #[arg(long, default_value_t = 800)]
    width: u32,
    /// Image height in pixels.
    #[arg(long, default_value_t = 600)]
    height: u32,
    /// Camera azimuth about +z, degrees (default: the view that shows the most).
    #[arg(long, allow_negative_numbers = true)]
    azimuth: Option<f64>,
    /// Camera elevation above the xy plane, degrees (default: the view that shows the most).
    #[arg(long, allow_negative_numbers = true)]
    elevation: Option<f64>,
    /// Overwrite an existing file.
    #[arg(long)]
    force: bool,
    /// Print one JSON document.
    #[arg(long)]
    json: bool,
}

pub fn run(db: &Path, args: &Args) -> anyhow::Result<i32> {
    if args.out.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref()
        != Some("png")
    {
        bail!("--out {} must end in .png", args.out.display());
    }
    if args.out.exists() && !args.force {
        bail!("{} already exists; pass --force to overwrite it", args.out.display());
    }
    let store = Store::open(db, Access::Read)?;
    let r = store.read()?;
    let o = r.require_object(&args.key)?;
    let mesh = r.mesh(&o.key)?.ok_or_else(|| anyhow!("object {} has no mesh", o.key))?;
    let mut marks: Vec<(u32, GraspMark)> = Vec::new();
    let mut sampled = false;
    if let Some(set) = r.grasps(&o.key)?.filter(|s| s.content_hash == o.content_hash) {
        let pf = |i: usize| {
            set.quality.as_ref().and_then(|q| q.labels.get(i)).map_or(f64::NAN, |l| l.pf)
        };
        sampled = true;
        marks = set
            .grasps
            .iter()
            .enumerate()
            .map(|(i, g)| {
                (
                    g.id,
                    GraspMark {
                        center: g.center,
                        axis: g.axis,
                        width: g.width,
                        contacts: g.contacts,
                        score: pf(i),
                    },
                )
            })
            .collect();
        if set.quality.is_some() {
            marks.sort_by(|a, b| b.1.score.total_cmp(&a.1.score).then(a.0.cmp(&b.0)));
        }
        marks.truncate(args.grasps);
    }
    if marks.is_empty() && args.grasps > 0 && sampled {
        bail!(
            "object {} got no grasps (`dexnet show {}` says why); pass --grasps 0 to draw the object alone; nothing was written",
            o.key,
            o.key
        );
    }
    if marks.is_empty() && args.grasps > 0 {
        bail!(
            "object {} has no grasps yet: run `dexnet build` first (or pass --grasps 0 to draw the object alone); nothing was written",
            o.key
        );
    }
    let labelled = marks.iter().any(|m| m.1.score.is_finite());
    let opts = PictureOptions {
        width: args.width,
        height: args.height,
        azimuth_deg: args.azimuth.unwrap_or(35.0),
        elevation_deg: args.elevation.unwrap_or(25.0),
        auto_view: args.azimuth.is_none() && args.elevation.is_none(),
        score_range: labelled.then_some((0.0, 1.0)),
        // Finger pads of a parallel-jaw gripper, to scale: 2 cm across, 8 mm thick.
        finger: Some((0.02, 0.008)),
        ..PictureOptions::default()
    };
    let verts: Vec<[f64; 3]> = mesh.vertices.iter().map(|p| [p.x, p.y, p.z]).collect();
    let grasps: Vec<GraspMark> = marks.iter().map(|m| m.1.clone()).collect();
    let png = render_picture(&verts, &mesh.faces, &grasps, &opts)
        .map_err(|e| anyhow!("cannot draw {}: {e}", o.key))?;
    std::fs::write(&args.out, &png)
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    if args.json {
        let drawn: Vec<_> = marks.iter().map(|(id, m)| json!({"id": id, "pf": if m.score.is_nan() { None } else { Some(m.score) }})).collect();
        super::output::json(
            &json!({"object": o.key, "out": args.out.display().to_string(), "grasps": drawn}),
        )?;
    } else {
        super::output::lines(&format!("wrote {} ({} grasps)\n", args.out.display(), marks.len()))?;
    }
    Ok(0)
}

//! `dexnet render KEY --out FILE.png [--grasps N]`: a picture of the object with its best grasps
//! (by stored P_F), each drawn as two finger pads to scale at its contacts and coloured by P_F on
//! a fixed 0 (red) to 1 (green) scale with a legend, hidden parts dashed, from the view that
//! shows the most of the object and its grasps unless --azimuth/--elevation say otherwise.
//! When the object has current approaches for a gripper with geometry (`build --gripper`), the
//! best few grasps with a free approach (`--hands`; drawn even when outside `--grasps`) also get
//! the hand, translucent, at their best approach.

use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow, bail};
use serde_json::json;

use crate::gripper::HandModel;
use crate::gripper::approach::{approach_at, hand_rotation};
use crate::math::Vector3;
use crate::records::v2::{ApproachSetRecord, approach_grasps_hash};
use crate::store::{Access, Store};
use crate::viz::picture::{GraspMark, HandMark, PictureOptions, render_picture};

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
    /// How many of the best drawn grasps to show with the gripper at their best approach, when
    /// the object has approaches for a gripper with geometry (0: none).
    #[arg(long, default_value_t = 3)]
    hands: usize,
    /// The gripper description (shipped name or .toml file) to draw the hand from (default:
    /// the shipped one the approaches were computed for); it must be the same hand.
    #[arg(long, value_name = "NAME|FILE")]
    gripper: Option<String>,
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
    let mut hands: Vec<(u32, HandMark)> = Vec::new();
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
        let ranked = std::mem::take(&mut marks);
        marks = ranked.iter().take(args.grasps).cloned().collect();
        // Approaches count only while they describe these very grasps, and only for a hand
        // with geometry (the ideal jaws have nothing to draw).
        let approaches = r.approaches(&o.key)?.filter(|a| {
            a.params.samples > 0
                && a.approaches.len() == set.grasps.len()
                && a.grasps_hash == approach_grasps_hash(&set.grasps)
        });
        if let Some(a) = approaches.filter(|_| args.hands > 0) {
            let model = hand_model(&a, args.gripper.as_deref())?;
            let boxes: Vec<([f64; 3], [f64; 3])> = model
                .boxes(a.params.opening)
                .iter()
                .map(|b| ((b.min - model.tcp).into(), (b.max - model.tcp).into()))
                .collect();
            // The best grasps that have a free approach, drawn or not: those not among the
            // drawn grasps are added to them, so every hand has its grasp.
            for (id, mark) in &ranked {
                let Some(i) = set.grasps.iter().position(|g| g.id == *id) else { continue };
                let Some(best) = a.approaches[i].best else { continue };
                let g = &set.grasps[i];
                let (center, axis) = (Vector3::from(g.center), Vector3::from(g.axis));
                let rot = hand_rotation(&axis, &approach_at(&center, &axis, best, a.params.angles));
                let rotation = [0, 1, 2].map(|r| [0, 1, 2].map(|c| rot[(r, c)]));
                // Boxes are relative to the fingertip centre, which sits on the grasp centre.
                hands.push((*id, HandMark { boxes: boxes.clone(), rotation, origin: g.center }));
                if !marks.iter().any(|m| m.0 == *id) {
                    marks.push((*id, mark.clone()));
                }
                if hands.len() == args.hands {
                    break;
                }
            }
        }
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
        hands: hands.iter().map(|h| h.1.clone()).collect(),
        ..PictureOptions::default()
    };
    let verts: Vec<[f64; 3]> = mesh.vertices.iter().map(|p| [p.x, p.y, p.z]).collect();
    let grasps: Vec<GraspMark> = marks.iter().map(|m| m.1.clone()).collect();
    let png = render_picture(&verts, &mesh.faces, &grasps, &opts)
        .map_err(|e| anyhow!("cannot draw {}: {e}", o.key))?;
    std::fs::write(&args.out, &png)
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    if args.json {
        let drawn: Vec<_> = marks
            .iter()
            .map(|(id, m)| {
                json!({
                    "id": id,
                    "pf": if m.score.is_nan() { None } else { Some(m.score) },
                    "hand": hands.iter().any(|h| h.0 == *id),
                })
            })
            .collect();
        super::output::json(
            &json!({"object": o.key, "out": args.out.display().to_string(), "grasps": drawn}),
        )?;
    } else {
        let with = if hands.is_empty() {
            String::new()
        } else {
            format!(", {} with the gripper", hands.len())
        };
        super::output::lines(&format!(
            "wrote {} ({} grasps{with})\n",
            args.out.display(),
            marks.len()
        ))?;
    }
    Ok(0)
}

/// The hand the approaches `a` were computed with: `--gripper` if given, else the shipped
/// description of that name; refused when its geometry is not the one stored.
fn hand_model(a: &ApproachSetRecord, given: Option<&str>) -> anyhow::Result<HandModel> {
    let name = given.unwrap_or(&a.params.gripper);
    let model = HandModel::resolve(name).map_err(|e| match given {
        Some(_) => anyhow!("{e}"),
        None => anyhow!(
            "the approaches were computed for gripper {:?}, which is not shipped: pass its description with --gripper FILE (or --hands 0); nothing was written",
            a.params.gripper
        ),
    })?;
    if blake3::Hash::from(model.hash()).to_hex().as_str() != a.params.gripper_hash {
        bail!(
            "gripper {name} is not the hand the approaches were computed for ({}): pass that description with --gripper, or rebuild with `dexnet build --gripper {name}`; nothing was written",
            a.params.gripper
        );
    }
    Ok(model)
}

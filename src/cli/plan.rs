//! `dexnet plan KEY | --mesh FILE [--policy dexnet|thompson|uniform] [--iterations T]
//! [--neighbors M] [--seed S] [--json]`: robust grasp planning on one object (DESIGN 2.7). The
//! candidates are the object's stored grasps (sampled in memory when it has none, or for
//! `--mesh`); each iteration draws one perturbed force-closure sample of the chosen grasp; the
//! grasps are printed best first by their 75% lower confidence bound. Never writes the database.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, anyhow, bail};
use serde_json::json;

use super::output::vec3;
use crate::embed::Embedder;
use crate::grasp::Gripper;
use crate::grasp::antipodal::{self, SamplerParams};
use crate::mesh::TriMesh;
use crate::pipeline::build::{BuildOptions, grasp_set_record, object_rng, torque_scale};
use crate::pipeline::embed::ModelSource;
use crate::pipeline::index::Similarity;
use crate::pipeline::plan::{self, PlanObject};
use crate::planner::Policy;
use crate::planner::bandit::ArmModel;
use crate::planner::kernel::{Bandwidths, ObjectFeatures};
use crate::sdf::{GridValues, SdfParams, SdfView};
use crate::store::{Access, Store};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// A stored object's key.
    #[arg(required_unless_present = "mesh", conflicts_with = "mesh")]
    key: Option<String>,
    /// A mesh file to plan on instead (the database is only read, for priors).
    #[arg(long, value_name = "FILE")]
    mesh: Option<PathBuf>,
    /// With --mesh: the file is a metric scan, keep its scale.
    #[arg(long, requires = "mesh")]
    scanned: bool,
    /// dexnet (correlated, priors from similar objects), thompson or uniform.
    #[arg(long, default_value = "dexnet")]
    policy: String,
    /// T: quality samples to draw.
    #[arg(long, default_value_t = 2000)]
    iterations: usize,
    /// M: nearest stored objects whose grasps give the priors.
    #[arg(long, default_value_t = 10)]
    neighbors: usize,
    /// Seed of the plan's random streams.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Kernel bandwidths C_g,C_d,C_s (default: those `dexnet experiment` fitted and stored, else
    /// built-in defaults).
    #[arg(long, value_name = "G,D,S", value_delimiter = ',')]
    bandwidths: Option<Vec<f64>>,
    /// K: candidates to sample when the object has no stored grasps (and for --mesh).
    #[arg(long, default_value_t = SamplerParams::default().num_grasps)]
    grasps: usize,
    /// How many ranked grasps to print.
    #[arg(long, default_value_t = 10)]
    top: usize,
    /// Print one JSON document.
    #[arg(long)]
    json: bool,
}

/// Candidates computed in memory: the grid they were found on, and their record.
struct Fresh {
    grid: crate::sdf::SdfGrid,
    object: PlanObject,
    torque: f64,
}

/// SDF, antipodal grasps and features of `mesh`, none of it stored, with the build's defaults.
fn fresh(
    mesh: &TriMesh,
    key: &str,
    content_hash: [u8; 32],
    k: usize,
    seed: u64,
    embedding: Vec<f32>,
) -> anyhow::Result<Fresh> {
    let opts = BuildOptions {
        sampler: SamplerParams { num_grasps: k, ..SamplerParams::default() },
        seed,
        ..BuildOptions::default()
    };
    let grid = crate::sdf::compute(mesh, &SdfParams::default())
        .map_err(|e| anyhow!("cannot compute the SDF of {key}: {e}"))?;
    let view = grid.view();
    let mut rng = object_rng(seed, &content_hash, "grasps", 0);
    let sampled = antipodal::sample(mesh, &view, &opts.gripper, &opts.sampler, &mut rng);
    let set = grasp_set_record(
        &sampled,
        crate::pipeline::build::grasp_params_record(&opts),
        content_hash,
    );
    let feats =
        crate::pipeline::features::feature_set(&view, &set.grasps, content_hash, &opts.features);
    let features = ObjectFeatures {
        embedding,
        grasps: plan::grasp_features(
            &set.grasps,
            Some((feats.values.as_slice(), feats.len as usize)),
        ),
    };
    let object = PlanObject {
        key: key.to_string(),
        category: None,
        content_hash,
        grasps: set.grasps,
        features,
        valid: feats.valid,
        counts: None,
        quality: None,
    };
    Ok(Fresh { grid, object, torque: torque_scale(mesh) })
}

pub fn run(db: &Path, args: &Args) -> anyhow::Result<i32> {
    let policy: Policy = args.policy.parse()?;
    if args.iterations == 0 {
        bail!("--iterations must be at least 1");
    }
    let store = Store::open(db, Access::Read)?;
    let r = store.read()?;
    let dbs = db.display().to_string();
    let sim = Similarity::load(&r, &dbs).ok();
    let bandwidths = match &args.bandwidths {
        Some(v) if v.len() != 3 => {
            bail!("--bandwidths takes three numbers C_g,C_d,C_s, not {}", v.len())
        }
        Some(v) => Bandwidths { grasp: v[0], gradient: v[1], shape: v[2] },
        None => plan::stored_bandwidths(&r)?.unwrap_or_default(),
    };
    bandwidths.validate()?;
    let needs_priors = policy == Policy::Dexnet && args.neighbors > 0;

    // The object: stored, or computed in memory.
    let (name, mesh_for_fresh, hash, embedding, exclude) = match (&args.key, &args.mesh) {
        (Some(key), _) => {
            let o = r
                .object(key)?
                .ok_or_else(|| anyhow!("no object {key:?} in {dbs}; `dexnet ls` lists the keys"))?;
            let emb = sim
                .as_ref()
                .and_then(|s| s.embedding_of(key))
                .map(<[f32]>::to_vec)
                .unwrap_or_default();
            let stored = r
                .grasps(key)?
                .is_some_and(|s| s.content_hash == o.content_hash && !s.grasps.is_empty());
            let mesh = if stored {
                None
            } else {
                Some(r.mesh(key)?.ok_or_else(|| anyhow!("object {key} has no mesh"))?)
            };
            (key.clone(), mesh, o.content_hash, emb, Some(key.clone()))
        }
        (None, Some(path)) => {
            let mesh = super::meshfile::canonical_mesh(path, args.scanned)?;
            let bytes =
                std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
            let hash: [u8; 32] = blake3::hash(&bytes).into();
            let emb = if needs_priors {
                let sim = sim.as_ref().ok_or_else(|| anyhow!("database {dbs} has no similarity index for priors: run `dexnet build`, or plan with --policy thompson"))?;
                let source = ModelSource::of_database(&r)?;
                let mut embedder = Embedder::new(source.open()?);
                let pooled = embedder
                    .pooled_features(&mesh)
                    .with_context(|| format!("cannot embed {}", path.display()))?;
                sim.pca
                    .project(&pooled)
                    .map_err(|e| anyhow!("cannot project {}: {e}", path.display()))?
            } else {
                Vec::new()
            };
            (path.display().to_string(), Some(mesh), hash, emb, None)
        }
        (None, None) => unreachable!("clap requires KEY or --mesh"),
    };
    let fresh = match &mesh_for_fresh {
        Some(mesh) => Some(fresh(mesh, &name, hash, args.grasps, args.seed, embedding.clone())?),
        None => None,
    };
    let object = match &fresh {
        Some(f) => f.object.clone(),
        None => plan::load_object(&r, &name, embedding.clone())?,
    };
    if object.grasps.is_empty() {
        bail!("no antipodal grasp candidates were found on {name}");
    }

    // Priors from the M nearest stored objects.
    let priors = match (&sim, needs_priors) {
        (Some(s), true) => plan::priors(
            &r,
            s,
            &object.features.embedding,
            args.neighbors,
            exclude.as_deref(),
            &|_| true,
        )?,
        (None, true) => bail!(
            "database {dbs} has no similarity index for priors: run `dexnet build`, or plan with --policy thompson"
        ),
        _ => Vec::new(),
    };
    let model = if policy == Policy::Dexnet {
        let p: Vec<_> = priors.iter().map(|p| p.2.clone()).collect();
        ArmModel::from_features(&object.features, &p, &bandwidths)?
    } else {
        ArmModel::independent(object.grasps.len())?
    };
    let model = Arc::new(model);
    let (choices, samples) = plan::run_rngs(args.seed, &hash, &format!("plan/{}", policy.name()));
    let start = std::time::Instant::now();
    let ranked = match &fresh {
        Some(f) => {
            let params = plan::robust_params(None, f.torque, Gripper::default());
            plan_on(
                &f.grid.view(),
                &object,
                params,
                model,
                choices,
                samples,
                args.iterations,
                policy,
            )
        }
        None => {
            let sdfs = r.sdfs()?;
            let guard = sdfs.get(&name)?.ok_or_else(|| {
                anyhow!("object {name} has grasps but no SDF: run `dexnet build`")
            })?;
            let view = guard
                .record()?
                .view()
                .map_err(|e| anyhow!("the SDF of {name} is unusable: {e}"))?;
            let torque = object.quality.as_ref().map_or_else(
                || r.mesh(&name).ok().flatten().map_or(1.0, |m| torque_scale(&m)),
                |q| q.torque_scale,
            );
            let params = plan::robust_params(object.quality.as_ref(), torque, Gripper::default());
            plan_on(&view, &object, params, model, choices, samples, args.iterations, policy)
        }
    };
    let seconds = start.elapsed().as_secs_f64();
    let pf = object.pf();
    let rows: Vec<serde_json::Value> = ranked
        .iter()
        .take(args.top)
        .map(|a| {
            let g = &object.grasps[a.arm];
            json!({
                "id": g.id,
                "center": vec3(&g.center),
                "axis": vec3(&g.axis),
                "width": g.width,
                "lcb": a.lcb,
                "mean": a.mean,
                "stored_pf": pf.as_ref().map(|p| p[a.arm]),
            })
        })
        .collect();
    if args.json {
        let neighbors: Vec<_> =
            priors.iter().map(|(k, d, _)| json!({"key": k, "distance": d})).collect();
        super::output::json(&json!({
            "object": name,
            "policy": policy.name(),
            "iterations": args.iterations,
            "candidates": object.grasps.len(),
            "neighbors": neighbors,
            "bandwidths": {"grasp": bandwidths.grasp, "gradient": bandwidths.gradient, "shape": bandwidths.shape},
            "seconds": seconds,
            "grasps": rows,
        }))?;
    } else {
        let mut t = format!(
            "{name}: {} candidates, policy {}, {} iterations in {:.3} s, priors from {} objects\n  rank    id      lcb     mean  stored P_F\n",
            object.grasps.len(),
            policy.name(),
            args.iterations,
            seconds,
            priors.len()
        );
        for (i, row) in rows.iter().enumerate() {
            let spf = row["stored_pf"].as_f64().map_or("-".to_string(), |v| format!("{v:.3}"));
            t.push_str(&format!(
                "  {:>4} {:>5} {:>8.3} {:>8.3}  {spf}\n",
                i + 1,
                row["id"].as_u64().unwrap_or(0),
                row["lcb"].as_f64().unwrap_or(0.0),
                row["mean"].as_f64().unwrap_or(0.0)
            ));
        }
        super::output::lines(&t)?;
    }
    Ok(0)
}

#[allow(clippy::too_many_arguments)]
fn plan_on<V: ?Sized + GridValues>(
    view: &SdfView<'_, V>,
    object: &PlanObject,
    params: crate::quality::robust::RobustParams,
    model: Arc<ArmModel>,
    choices: rand_chacha::ChaCha8Rng,
    samples: rand_chacha::ChaCha8Rng,
    iterations: usize,
    policy: Policy,
) -> Vec<crate::planner::bandit::Ranked> {
    let mut reward = plan::ClosureReward::new(view, &object.grasps, params, samples);
    plan::run_plan(policy, model, choices, &mut reward, iterations, |_, _| {})
}

//! `dexnet build`: compute every missing stage (SDF, grasps, P_F, features, embeddings, index) for
//! every object.

use std::path::Path;

use anyhow::Context;
use serde_json::json;

use crate::grasp::Gripper;
use crate::grasp::antipodal::SamplerParams;
use crate::pipeline::build;
use crate::pipeline::options::{BuildOptions, QualityOptions};
use crate::pipeline::shard::{self, Shard};
use crate::pipeline::stages;
use crate::sdf::SdfParams;
use crate::store::{Access, Store};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Worker threads (default: one per core).
    #[arg(long, short = 'j')]
    jobs: Option<usize>,
    /// Build only the objects whose keys match these globs (`*`, `?`; repeat or comma-separate).
    #[arg(long, value_name = "GLOB", value_delimiter = ',')]
    objects: Vec<String>,
    /// Stages to run, comma-separated (default: all).
    #[arg(long, value_delimiter = ',', value_parser = clap::builder::PossibleValuesParser::new(stages::names()))]
    stages: Vec<String>,
    /// SDF grid cells per axis.
    #[arg(long, default_value_t = SdfParams::default().dim)]
    sdf_dim: u32,
    /// SDF padding cells on each side of the longest axis.
    #[arg(long, default_value_t = SdfParams::default().padding)]
    sdf_padding: u32,
    /// Grasp candidates per object (K).
    #[arg(long, default_value_t = SamplerParams::default().num_grasps)]
    grasps: usize,
    /// Mean friction coefficient.
    #[arg(long, default_value_t = SamplerParams::default().friction)]
    friction: f64,
    /// Gripper maximum opening, metres.
    #[arg(long, default_value_t = crate::math::GRIPPER_WIDTH)]
    gripper_width: f64,
    /// The gripper whose collision-free approaches the approaches stage searches: a shipped name
    /// (generic, panda, robotiq-2f85, yumi) or a description file (.toml, see the README).
    /// Stored with the build parameters: changing it recomputes the approaches.
    #[arg(long, value_name = "NAME|FILE", default_value = crate::gripper::DEFAULT_GRIPPER)]
    gripper: String,
    /// Approach angles searched around each grasp's closing axis (at most 64).
    #[arg(long, default_value_t = crate::gripper::approach::DEFAULT_ANGLES)]
    approach_angles: u32,
    /// Monte Carlo samples per grasp for P_F (N).
    #[arg(long, default_value_t = 500)]
    samples: usize,
    /// Another CNN for the embedding stage: an ONNX file (same input and output shapes as the
    /// shipped one) or a compiled-in model's name (dexnet-mvcnn32-v2, the default for new
    /// databases, or dexnet-mvcnn32-v1); it becomes the database's model and every embedding
    /// is recomputed with it. Without it a database keeps the model it was embedded with.
    #[arg(long, value_name = "PATH")]
    model: Option<std::path::PathBuf>,
    /// Refit the PCA on every object and rebuild the similarity index.
    #[arg(long)]
    refit_pca: bool,
    /// Build seed: the same inputs and seed give identical records.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Build only share I of N of the objects (by a stable hash of the key) into a shard file.
    /// Without a value, I and N come from Slurm (SLURM_ARRAY_TASK_ID, SLURM_ARRAY_TASK_COUNT) or
    /// Kubernetes (JOB_COMPLETION_INDEX, with --shards N).
    #[arg(long, value_name = "I/N", num_args = 0..=1, default_missing_value = "env")]
    shard: Option<String>,
    /// The shard count N when the index comes from the environment. Needed with
    /// JOB_COMPLETION_INDEX; with Slurm it makes the array task ids the shard indices 0..N-1, so a
    /// resubmission of some ids (`sbatch --array=3,17`) builds those shards.
    #[arg(long, value_name = "N")]
    shards: Option<u32>,
    /// Where the shard file goes (default: beside the database, `NAME.shard-I-of-N.redb`).
    #[arg(long, value_name = "PATH")]
    shard_out: Option<std::path::PathBuf>,
    /// Print one JSON document.
    #[arg(long)]
    json: bool,
}

pub fn run(db: &Path, args: &Args) -> anyhow::Result<i32> {
    if args.sdf_dim < 2 * args.sdf_padding + 3 {
        anyhow::bail!(
            "--sdf-dim {} is too small for --sdf-padding {}: it needs at least {}",
            args.sdf_dim,
            args.sdf_padding,
            2 * args.sdf_padding + 3
        );
    }
    if args.sdf_dim > 1024 {
        anyhow::bail!("--sdf-dim {} is larger than the supported 1024", args.sdf_dim);
    }
    if !(1..=crate::gripper::approach::MAX_ANGLES).contains(&args.approach_angles) {
        anyhow::bail!(
            "--approach-angles must be from 1 to {}, not {}",
            crate::gripper::approach::MAX_ANGLES,
            args.approach_angles
        );
    }
    let hand = crate::gripper::HandModel::resolve(&args.gripper)?;
    let shard = match args.shard.as_deref() {
        None => None,
        Some("env") => Some(Shard::from_env(|k| std::env::var(k).ok(), args.shards)?),
        Some(s) => Some(Shard::parse(s)?),
    };
    let (store, shard_path) = match shard {
        None => (Store::open(db, Access::Write)?, None),
        Some(sh) => {
            let out = args.shard_out.clone().unwrap_or_else(|| shard::default_shard_path(db, sh));
            let dest = shard::open_shard(db, sh, &out, &super::progress::Bar::new(args.json))?;
            (dest, Some(out))
        }
    };
    let opts = BuildOptions {
        stages: (!args.stages.is_empty()).then(|| args.stages.clone()),
        objects: args.objects.clone(),
        sdf: SdfParams { dim: args.sdf_dim, padding: args.sdf_padding },
        gripper: Gripper { max_width: args.gripper_width },
        hand,
        approach: crate::gripper::approach::ApproachParams {
            angles: args.approach_angles,
            ..Default::default()
        },
        sampler: SamplerParams {
            num_grasps: args.grasps,
            friction: args.friction,
            ..SamplerParams::default()
        },
        quality: QualityOptions { samples: args.samples, ..Default::default() },
        features: Default::default(),
        model: args.model.clone(),
        refit_pca: args.refit_pca,
        seed: args.seed,
    };
    if !(args.friction >= 0.0 && args.friction.is_finite()) {
        anyhow::bail!("--friction must be a finite number at least 0, not {}", args.friction);
    }
    if !(args.gripper_width > 0.0 && args.gripper_width.is_finite()) {
        anyhow::bail!(
            "--gripper-width must be a positive number of metres, not {}",
            args.gripper_width
        );
    }
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(j) = args.jobs {
        if j == 0 {
            anyhow::bail!("--jobs must be at least 1");
        }
        pool = pool.num_threads(j);
    }
    let pool = pool.build().context("starting the worker threads")?;
    let bar = super::progress::Bar::new(args.json).stop_on_ctrl_c();
    let start = std::time::Instant::now();
    let report = pool.install(|| build::run(&store, &opts, &bar))?;
    if shard_path.is_some() {
        shard::record_built(&store, &opts, &report)?;
    }
    let seconds = start.elapsed().as_secs_f64();
    if !report.unmatched.is_empty() {
        let keys = store.read()?.objects()?;
        let hint =
            crate::keys::suggestion(&report.unmatched[0], keys.iter().map(|o| o.key.as_str()));
        anyhow::bail!(
            "no object matches --objects {}{hint}; `dexnet ls` lists the keys",
            report.unmatched.join(",")
        );
    }
    let short = report.shortfalls.as_ref().filter(|s| s.short > 0);
    if args.json {
        let stages: Vec<_> = report
            .stages
            .iter()
            .map(|c| json!({"stage": c.stage, "computed": c.computed, "up_to_date": c.up_to_date, "waiting": c.waiting}))
            .collect();
        let failed: Vec<_> = report
            .failed
            .iter()
            .map(|f| json!({"key": f.key, "stage": f.stage, "error": f.error.to_string()}))
            .collect();
        let errors: Vec<_> = report
            .errors
            .iter()
            .map(|(s, e)| json!({"stage": s, "error": e.to_string()}))
            .collect();
        let model = crate::pipeline::stages::embedding::ModelSource::of_database(&store.read()?)?;
        let mut doc = json!({"objects": report.objects, "stages": stages, "failed": failed,
            "errors": errors, "stopped": report.stopped, "seconds": seconds,
            "embedding_model": {"name": model.name, "id": model.id, "default": model.is_default()}});
        if let Some(s) = &report.shortfalls {
            doc["grasps"] = json!({
                "wanted": s.wanted, "sampled": s.sampled, "short": s.short, "none": s.none,
                "below_two_thirds": s.far_short,
                "reasons": s.reasons.iter().map(|(r, n)| json!({"reason": r.code(), "objects": n, "advice": r.advice()})).collect::<Vec<_>>(),
            });
        }
        if let Some(p) = &shard_path {
            doc["shard"] = json!(p.display().to_string());
        }
        super::output::json(&doc)?;
    } else {
        for f in &report.failed {
            eprintln!("dexnet: {} failed for {}: {}", f.stage, f.key, f.error);
        }
        for (s, e) in &report.errors {
            eprintln!("dexnet: the {s} stage did not run: {e}");
        }
        let mut t = String::new();
        for c in &report.stages {
            t.push_str(&format!(
                "{}: computed {}, already up to date {}{}\n",
                c.stage,
                c.computed,
                c.up_to_date,
                if c.waiting > 0 {
                    format!(", waiting for inputs {}", c.waiting)
                } else {
                    String::new()
                }
            ));
        }
        let model = crate::pipeline::stages::embedding::ModelSource::of_database(&store.read()?)?;
        if !model.is_default() && report.stages.iter().any(|c| c.stage == "embedding") {
            t.push_str(&format!(
                "embedding model: {} ({}), this database's; new databases get {}: `--model {}` re-embeds with it\n",
                model.name,
                model.id,
                crate::embed::model::SHIPPED_MODEL_NAME,
                crate::embed::model::SHIPPED_MODEL_NAME
            ));
        }
        if let Some(s) = short {
            t.push_str(&format!(
                "{} of {} objects have fewer than {} grasps ({} none, {} fewer than {}):\n",
                s.short,
                s.sampled,
                s.wanted,
                s.none,
                s.far_short,
                (2 * s.wanted).div_ceil(3)
            ));
            for (r, n) in &s.reasons {
                t.push_str(&format!("  {n} mostly {}\n", r.advice()));
            }
            t.push_str("  `dexnet ls --where 'grasps<N'` lists them\n");
        }
        t.push_str(&format!(
            "{} objects, {} failed{}, {seconds:.1} s\n",
            report.objects,
            report.failed.len(),
            if short.is_some() { ", some short of grasps (above)" } else { "" }
        ));
        if let Some(p) = &shard_path {
            t.push_str(&format!(
                "shard written to {}; fold it in with `dexnet merge`\n",
                p.display()
            ));
        }
        super::output::lines(&t)?;
    }
    if report.stopped {
        eprintln!(
            "dexnet: build stopped (Ctrl-C or SIGTERM); finished objects are kept: run the same `dexnet build` again to resume"
        );
        return Ok(130);
    }
    Ok(if report.failed.is_empty() && report.errors.is_empty() { 0 } else { 1 })
}

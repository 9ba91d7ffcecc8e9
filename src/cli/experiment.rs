//! `dexnet experiment [--test N] [--trials 25] [--iterations 2000] [--out DIR] [--show KEY...]
//! [--priors N,...] [--update-scale tune|S] [--bandwidth-scale S,...] [--uncertainty U]`: the
//! paper's convergence study (DESIGN 2.8). Writes `DIR/report.md` (each result beside the
//! paper's), `DIR/convergence.csv` (iteration, policy, mean normalised P_F, standard error),
//! `DIR/convergence.svg` and `.png` (like the paper's Fig. 5), `DIR/objects.csv` (per test object
//! and policy: normalised P_F at iterations 1, 10, 100, 1000 and T, the iterations needed to
//! reach the best value Thompson sampling reaches, and the gain over Thompson sampling),
//! `DIR/summary.json`, and for each `--show KEY` and the objects with the largest and smallest
//! gain their own curves as `DIR/object-KEY.svg/.png` and each policy's pick after 100
//! iterations as `DIR/grasp-KEY-POLICY.png`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};

use crate::pipeline::experiment::{self, ExperimentOptions, Variant};
use crate::pipeline::experiment_report;
use crate::planner::Policy;
use crate::planner::kernel::Bandwidths;
use crate::store::{Access, Store};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Test objects (chosen by a stable hash of their keys).
    #[arg(long, default_value_t = 20)]
    test: usize,
    /// Validation objects for fitting the kernel bandwidths.
    #[arg(long, default_value_t = 20)]
    validation: usize,
    /// Seeded runs per test object and policy.
    #[arg(long, default_value_t = 25)]
    trials: usize,
    /// T: iterations per run.
    #[arg(long, default_value_t = 2000)]
    iterations: usize,
    /// M: nearest prior objects for the dexnet policy.
    #[arg(long, default_value_t = 10)]
    neighbors: usize,
    /// Seed of the split, the trials and every policy's random stream.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Bandwidths C_g,C_d,C_s instead of fitting (and storing) them.
    #[arg(long, value_name = "G,D,S", value_delimiter = ',')]
    bandwidths: Option<Vec<f64>>,
    /// Where the results go.
    #[arg(long, default_value = "experiment")]
    out: PathBuf,
    /// Test objects to plot on their own.
    #[arg(long, value_name = "KEY")]
    show: Vec<String>,
    /// Also run three variants: `dexnet-priors-only` (Dex-Net's priors, no sharing of evidence
    /// between candidates), `dexnet-shared-updates` (evidence shared through the prior kernel
    /// itself: the behaviour before the update scale was tuned) and `dexnet-within-kernel`
    /// (sharing through a second kernel fitted for it on the validation objects).
    #[arg(long)]
    ablation: bool,
    /// Nested prior-set sizes (the paper's Fig. 5): one Dex-Net curve per size, with priors
    /// from the first N prior objects by a stable hash.
    #[arg(long, value_name = "N,N,...", value_delimiter = ',')]
    priors: Vec<usize>,
    /// The Dex-Net policy's update scale: `tune` (choose it on the validation objects by the
    /// bandit's outcome) or a number in [0, 1] multiplying C_g and C_d of the kernel that shares
    /// evidence between candidates (1: as widely as the priors, the behaviour before tuning).
    #[arg(long, default_value = "tune", value_name = "tune|S")]
    update_scale: String,
    /// With a given `--update-scale`: the most pseudo-observations an arm's prior may hold
    /// (`none`: uncapped, the paper). `tune` chooses the cap too.
    #[arg(long, default_value = "none", value_name = "none|C")]
    prior_cap: String,
    /// Validation objects `--update-scale tune` runs the bandit on.
    #[arg(long, default_value_t = 50)]
    tune_objects: usize,
    /// Seeded runs per validation object and setting for `--update-scale tune`.
    #[arg(long, default_value_t = 5)]
    tune_trials: usize,
    /// Extra Dex-Net curves with every bandwidth times each factor (the paper's Fig. 8:
    /// e.g. 0.1,10).
    #[arg(long, value_name = "S,S,...", value_delimiter = ',')]
    bandwidth_scale: Vec<f64>,
    /// Relabel the test objects' candidates (in memory) and sample at another uncertainty:
    /// `low` (0.0025 m, 0.05 rad, 0.05), `high` (0.01 m, 0.2 rad, 0.2), `default` (the stored
    /// labels), or three numbers sigma_t,sigma_r,sigma_gamma.
    #[arg(long, default_value = "default")]
    uncertainty: String,
    /// Worker threads (default: one per core).
    #[arg(long, short = 'j')]
    jobs: Option<usize>,
    /// Print one JSON document (the summary).
    #[arg(long)]
    json: bool,
}

pub fn run(db: &Path, args: &Args) -> anyhow::Result<i32> {
    if args.iterations == 0 || args.trials == 0 || args.test == 0 {
        bail!("--iterations, --trials and --test must be at least 1");
    }
    if args.bandwidths.as_ref().is_some_and(|v| v.len() != 3) {
        bail!("--bandwidths takes three numbers C_g,C_d,C_s");
    }
    let bandwidths =
        args.bandwidths.as_ref().map(|v| Bandwidths { grasp: v[0], gradient: v[1], shape: v[2] });
    if let Some(b) = &bandwidths {
        b.validate()?;
    }
    let prior_cap = match args.prior_cap.trim() {
        "none" => f64::INFINITY,
        c => match c.parse::<f64>() {
            Ok(v) if v >= 0.0 => v,
            _ => bail!(
                "--prior-cap {c}: give `none` or a number of pseudo-observations (at least 0)"
            ),
        },
    };
    let sharing = match args.update_scale.trim() {
        "tune" if prior_cap.is_finite() => bail!(
            "--prior-cap {}: `--update-scale tune` chooses the cap too; give --update-scale S to fix both",
            args.prior_cap
        ),
        "tune" => None,
        s => match s.parse::<f64>() {
            Ok(v) if (0.0..=1.0).contains(&v) => {
                Some(crate::planner::Sharing { update_scale: v, prior_cap })
            }
            _ => bail!("--update-scale {s}: give `tune` or a number from 0 to 1"),
        },
    };
    if let Some(x) = args.bandwidth_scale.iter().find(|x| !(x.is_finite() && **x > 0.0)) {
        bail!("--bandwidth-scale {x}: factors must be positive numbers");
    }
    if args.priors.contains(&0) {
        bail!("--priors: prior-set sizes must be at least 1");
    }
    let uncertainty = match experiment::uncertainty_preset(&args.uncertainty) {
        Some(u) => u,
        None => {
            let v: Vec<f64> =
                args.uncertainty.split(',').map(|x| x.trim().parse().unwrap_or(f64::NAN)).collect();
            if v.len() != 3 || v.iter().any(|x| !(x.is_finite() && *x >= 0.0)) {
                bail!(
                    "--uncertainty {}: give low, default, high or three non-negative numbers sigma_t,sigma_r,sigma_gamma",
                    args.uncertainty
                );
            }
            Some(crate::quality::robust::Uncertainty {
                sigma_translation: v[0],
                sigma_rotation: v[1],
                sigma_friction: v[2],
            })
        }
    };
    let opts = ExperimentOptions {
        test: args.test,
        validation: args.validation,
        trials: args.trials,
        iterations: args.iterations,
        neighbors: args.neighbors,
        seed: args.seed,
        bandwidths,
        sharing,
        tune_objects: args.tune_objects.max(1),
        tune_trials: args.tune_trials.max(1),
        uncertainty,
        policies: Policy::ALL
            .into_iter()
            .map(Variant::Plain)
            .chain(args.ablation.then_some(Variant::PriorsOnly))
            .chain(args.ablation.then_some(Variant::SharedUpdates))
            .chain(args.ablation.then_some(Variant::WithinKernel))
            .chain(
                args.bandwidth_scale
                    .iter()
                    .filter(|&&x| x != 1.0)
                    .map(|&x| Variant::bandwidth_scale(x)),
            )
            .collect(),
        prior_sizes: args.priors.clone(),
        pick_at: 100,
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    // Fitting stores the bandwidths, so the database is opened for writing.
    let store =
        Store::open(db, if opts.bandwidths.is_some() { Access::Read } else { Access::Write })?;
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(j) = args.jobs {
        pool = pool.num_threads(j.max(1));
    }
    let pool = pool.build().context("starting the worker threads")?;
    let planned = experiment::dataset_split(&store, &opts)?;
    if let Some(k) = args.show.iter().find(|k| !planned.test.contains(k)) {
        bail!("--show {k}: not one of the test objects ({})", planned.test.join(", "));
    }
    let bar = super::progress::Bar::new(args.json);
    let res = pool.install(|| experiment::run(&store, &opts, &bar))?;
    if res.objects.is_empty() {
        bail!(
            "no test object could be run ({} skipped); build more objects first",
            res.skipped.len()
        );
    }
    let t_max = res.iterations;
    let meshes = |key: &str| {
        let r = store.read().ok()?;
        let mesh = r.mesh(key).ok()??;
        let set = r.grasps(key).ok()??;
        Some(experiment_report::PictureMesh {
            vertices: mesh.vertices.iter().map(|p| [p.x, p.y, p.z]).collect(),
            faces: mesh.faces.clone(),
            contacts: set.grasps.iter().map(|g| g.contacts).collect(),
        })
    };
    let report = experiment_report::write(&res, &args.out, &args.show, &meshes)?;
    for key in &report.unshown {
        eprintln!("dexnet: --show {key}: the object was skipped, so it has no curves");
    }
    let summary = report.summary;
    let b = res.bandwidths;
    let ti = res.policies.iter().position(|&p| p == Variant::Plain(Policy::Thompson));
    let ts_best = ti.map(|i| res.mean[i].iter().copied().fold(0.0, f64::max));
    if args.json {
        super::output::json(&summary)?;
        return Ok(0);
    }
    let mut t = format!(
        "{} test objects x {} trials x {} iterations in {:.1} s; priors from {} objects, bandwidths C_g {:.4} C_d {:.4} C_s {:.4}{}\n",
        res.objects.len(),
        res.trials,
        t_max,
        res.seconds,
        res.split.prior.len(),
        b.grasp,
        b.gradient,
        b.shape,
        if res.fitted.is_some() { " (fitted, stored)" } else { "" }
    );
    match &res.tuning {
        Some(tu) => {
            let _ = writeln!(
                t,
                "sharing: update scale / prior cap {} (chosen on {} validation objects x {} trials; mean margin / worst: {})",
                experiment::sharing_name(&tu.chosen),
                tu.objects,
                tu.trials,
                tu.scores
                    .iter()
                    .map(|s| format!(
                        "{} {:+.4}/{:.1} SE",
                        experiment::sharing_name(&s.sharing),
                        s.mean_margin,
                        s.worst_margin_se
                    ))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        None => {
            let _ = writeln!(
                t,
                "sharing: update scale / prior cap {} (given)",
                experiment::sharing_name(&res.sharing)
            );
        }
    }
    if let Some(u) = res.uncertainty {
        let _ = writeln!(
            t,
            "test candidates relabelled at sigma_t {} sigma_r {} sigma_gamma {}",
            u.sigma_translation, u.sigma_rotation, u.sigma_friction
        );
    }
    for (asked, used) in &res.prior_sets {
        if asked > used {
            let _ = writeln!(
                t,
                "--priors {asked}: only {used} prior objects exist; that curve is `dexnet`"
            );
        }
    }
    let _ = writeln!(
        t,
        "{:<24} P_F@1   P_F@100  P_F@{t_max:<5} min    reaches Thompson's best ({:.3})  settles  speed-up  worst vs TS",
        "policy",
        ts_best.unwrap_or(f64::NAN)
    );
    for c in experiment_report::curve_summaries(&res) {
        let _ = writeln!(
            t,
            "{:<24} {:>6.3}  {:>7.3}  {:>8.3}  {:>5.3}  {:>30}  {:>7}  {:>8}  {:>8}",
            c.name,
            c.at[0],
            c.at[2],
            c.at[4],
            c.min,
            c.to_ts_best.map_or("not reached".to_string(), |r| r.to_string()),
            c.settles.map_or("never".to_string(), |r| r.to_string()),
            c.speedup.map_or("-".to_string(), |v| format!("{v:.2}x")),
            c.worst_vs_ts_se.map_or("-".to_string(), |v| format!("{v:.1} SE")),
        );
    }
    let ranked = experiment_report::by_gain(&res);
    for (what, o) in [("largest", ranked.first()), ("smallest", ranked.last())] {
        if let Some(o) = o {
            let n = o.neighbors.first();
            let _ = writeln!(
                t,
                "{what} gain over Thompson: {} ({}) {:+.3}; nearest prior {}",
                o.key,
                o.category.as_deref().unwrap_or("-"),
                o.gain.unwrap_or(f64::NAN),
                n.map_or("none".to_string(), |n| format!(
                    "{} at {:.3} ({})",
                    n.0,
                    n.1,
                    n.2.as_deref().unwrap_or("-")
                ))
            );
        }
    }
    if let Some(fit) = &res.fitted {
        use crate::planner::fit::Bound;
        let names = ["C_g (grasp distance)", "C_d (depthmap gradients)", "C_s (shape distance)"];
        for (name, bound) in names.iter().zip(fit.at_bounds()) {
            let why = match bound {
                Some(Bound::Upper) => {
                    "went to the top of the range searched: the validation objects' P_F barely changes with this distance, so the fit pools evidence as widely as allowed (the term hardly matters)"
                }
                Some(Bound::Lower) => {
                    "went to the bottom of the range searched: even close grasps or objects predicted each other poorly on the validation objects, so the fit shares almost nothing through this term (more or more similar prior objects may help)"
                }
                None => continue,
            };
            let _ = writeln!(t, "bandwidth {name} {why}");
        }
    }
    for (k, why) in &res.skipped {
        let _ = writeln!(t, "skipped {k}: {why}");
    }
    let _ = writeln!(
        t,
        "wrote {}/report.md, convergence.csv, .svg, .png, objects.csv, objects.svg, .png, summary.json",
        args.out.display()
    );
    super::output::lines(&t)?;
    Ok(0)
}

//! `dexnet experiment [--test N] [--trials 25] [--iterations 2000] [--out DIR] [--show KEY...]`:
//! the paper's convergence study (DESIGN 2.8). Writes `DIR/convergence.csv` (iteration, policy,
//! mean normalised P_F, standard error), `DIR/convergence.svg` and `.png` (like the paper's
//! Fig. 5), `DIR/objects.csv` (per test object and policy: normalised P_F at iterations 1, 10,
//! 100, 1000 and T, and the iterations needed to reach the best value Thompson sampling reaches),
//! `DIR/summary.json`, and for each `--show KEY` its own curves as `DIR/object-KEY.svg/.png`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};

use crate::pipeline::experiment::{self, ExperimentOptions, Variant, iterations_to_reach};
use crate::pipeline::experiment_report::{self, at};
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
    /// Also run two variants: `dexnet-priors-only` (Dex-Net's priors, no sharing of evidence
    /// between candidates) and `dexnet-within-kernel` (sharing through a second kernel fitted
    /// for it on the validation objects).
    #[arg(long)]
    ablation: bool,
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
    let opts = ExperimentOptions {
        test: args.test,
        validation: args.validation,
        trials: args.trials,
        iterations: args.iterations,
        neighbors: args.neighbors,
        seed: args.seed,
        bandwidths,
        policies: Policy::ALL
            .into_iter()
            .map(Variant::Plain)
            .chain(args.ablation.then_some(Variant::PriorsOnly))
            .chain(args.ablation.then_some(Variant::WithinKernel))
            .collect(),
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
    let report = experiment_report::write(&res, &args.out, &args.show)?;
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
    let _ = writeln!(
        t,
        "policy              P_F@1   P_F@100  P_F@{t_max:<5} iterations to Thompson's best ({:.3})",
        ts_best.unwrap_or(f64::NAN)
    );
    for (i, p) in res.policies.iter().enumerate() {
        let reach = ts_best.and_then(|b| iterations_to_reach(&res.mean[i], b));
        let _ = writeln!(
            t,
            "{:<18} {:>6.3}  {:>7.3}  {:>8.3}  {}",
            p.name(),
            at(&res.mean[i], 1),
            at(&res.mean[i], 100),
            at(&res.mean[i], t_max),
            reach.map_or("not reached".to_string(), |r| r.to_string())
        );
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
        "wrote {}/convergence.csv, .svg, .png, objects.csv, objects.svg, .png, summary.json",
        args.out.display()
    );
    super::output::lines(&t)?;
    Ok(0)
}

//! `dexnet experiment [--test N] [--trials 25] [--iterations 2000] [--out DIR] [--show KEY...]`:
//! the paper's convergence study (DESIGN 2.8). Writes `DIR/convergence.csv` (iteration, policy,
//! mean normalised P_F, standard error), `DIR/convergence.svg` and `.png` (like the paper's
//! Fig. 5), `DIR/objects.csv` (per test object and policy: normalised P_F at iterations 1, 10,
//! 100, 1000 and T, and the iterations needed to reach the best value Thompson sampling reaches),
//! `DIR/summary.json`, and for each `--show KEY` its own curves as `DIR/object-KEY.svg/.png`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use serde_json::json;

use crate::pipeline::experiment::{
    self, ExperimentOptions, ExperimentResult, Variant, iterations_to_reach,
};
use crate::planner::Policy;
use crate::planner::kernel::Bandwidths;
use crate::store::{Access, Store};
use crate::viz::Rgb;
use crate::viz::plot::{Figure, GridLayout, Series, grid_to_png, grid_to_svg};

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

fn color(p: Variant) -> Rgb {
    match p {
        Variant::Plain(Policy::Uniform) => Rgb::BLUE,
        Variant::Plain(Policy::Thompson) => Rgb::ORANGE,
        Variant::Plain(Policy::Dexnet) => Rgb::GREEN,
        Variant::PriorsOnly => Rgb::PURPLE,
        Variant::WithinKernel => Rgb::RED,
    }
}

fn figure(
    title: &str,
    res: &ExperimentResult,
    curves: &[Vec<f64>],
    stderr: Option<&[Vec<f64>]>,
) -> Figure {
    let mut f = Figure::new(title, "iteration", "normalised P_F");
    f.x_log = true;
    f.y_range = Some((0.0, 1.02));
    for (i, p) in res.policies.iter().enumerate() {
        let pts: Vec<(f64, f64)> =
            curves[i].iter().enumerate().map(|(t, &v)| ((t + 1) as f64, v)).collect();
        let mut s = Series::new(p.name(), color(*p), pts);
        if let Some(se) = stderr {
            s = s.with_band(curves[i].iter().zip(&se[i]).map(|(m, e)| (m - e, m + e)).collect());
        }
        f.series.push(s);
    }
    f
}

fn file_safe(key: &str) -> String {
    key.chars()
        .map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' })
        .collect()
}

/// Normalised P_F at iteration `t` (1-based), clamped to the run's length.
fn at(curve: &[f64], t: usize) -> f64 {
    curve.get(t.min(curve.len()).saturating_sub(1)).copied().unwrap_or(f64::NAN)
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
    let ti = res.policies.iter().position(|&p| p == Variant::Plain(Policy::Thompson));
    let ts_best = ti.map(|i| res.mean[i].iter().copied().fold(0.0, f64::max));

    // convergence.csv
    let mut csv = String::from("iteration,policy,mean_normalized_pf,std_error\n");
    for (i, p) in res.policies.iter().enumerate() {
        for t in 0..t_max {
            let _ = writeln!(
                csv,
                "{},{},{:.6},{:.6}",
                t + 1,
                p.name(),
                res.mean[i][t],
                res.stderr[i][t]
            );
        }
    }
    write(&args.out.join("convergence.csv"), csv.as_bytes())?;
    let title = format!("{} test objects x {} trials", res.objects.len(), res.trials);
    let fig = figure(&title, &res, &res.mean, Some(&res.stderr));
    write(&args.out.join("convergence.svg"), fig.to_svg(800, 500)?.as_bytes())?;
    write(&args.out.join("convergence.png"), &fig.to_png(800, 500)?)?;

    // Per object.
    let checkpoints = [1usize, 10, 100, 1000, t_max];
    let mut ocsv = String::from(
        "key,category,nearest_prior,nearest_distance,nearest_same_category,policy,pf_at_1,pf_at_10,pf_at_100,pf_at_1000,pf_at_T,iterations_to_ts_best\n",
    );
    let mut per_object = Vec::new();
    for o in &res.objects {
        let ts_obj_best = ti.map(|i| o.curves[i].iter().copied().fold(0.0, f64::max));
        let nearest = o.neighbors.first();
        let same = nearest.map(|n| n.2.is_some() && n.2 == o.category);
        let mut pols = serde_json::Map::new();
        for (i, p) in res.policies.iter().enumerate() {
            let reach = ts_obj_best.and_then(|b| iterations_to_reach(&o.curves[i], b));
            let _ = writeln!(
                ocsv,
                "{},{},{},{},{},{},{},{}",
                o.key,
                o.category.as_deref().unwrap_or(""),
                nearest.map_or("", |n| n.0.as_str()),
                nearest.map_or(String::new(), |n| format!("{:.4}", n.1)),
                same.map_or(String::new(), |s| s.to_string()),
                p.name(),
                checkpoints
                    .iter()
                    .map(|&t| format!("{:.4}", at(&o.curves[i], t)))
                    .collect::<Vec<_>>()
                    .join(","),
                reach.map_or(String::new(), |r| r.to_string()),
            );
            pols.insert(
                p.name().into(),
                json!({"at": checkpoints.iter().map(|&t| at(&o.curves[i], t)).collect::<Vec<_>>(), "iterations_to_ts_best": reach}),
            );
        }
        per_object.push(json!({
            "key": o.key, "category": o.category, "candidates": o.candidates, "best_pf": o.best_pf,
            "nearest": nearest.map(|n| json!({"key": n.0, "distance": n.1, "category": n.2})),
            "policies": pols,
        }));
    }
    write(&args.out.join("objects.csv"), ocsv.as_bytes())?;
    for key in &args.show {
        let Some(o) = res.objects.iter().find(|o| &o.key == key) else {
            eprintln!("dexnet: --show {key}: the object was skipped, so it has no curves");
            continue;
        };
        let f = figure(
            &format!("{} ({})", o.key, o.category.as_deref().unwrap_or("-")),
            &res,
            &o.curves,
            None,
        );
        let stem = args.out.join(format!("object-{}", file_safe(key)));
        write(&stem.with_extension("svg"), f.to_svg(640, 420)?.as_bytes())?;
        write(&stem.with_extension("png"), &f.to_png(640, 420)?)?;
    }
    // All test objects as small multiples.
    let figs: Vec<Figure> = res
        .objects
        .iter()
        .map(|o| {
            let mut f = figure(&o.key, &res, &o.curves, None);
            f.legend = false;
            f
        })
        .collect();
    let layout = GridLayout {
        cols: 4,
        cell_width: 320,
        cell_height: 220,
        title: "per test object".into(),
        shared_legend: true,
    };
    write(&args.out.join("objects.svg"), grid_to_svg(&figs, &layout)?.as_bytes())?;
    write(&args.out.join("objects.png"), &grid_to_png(&figs, &layout)?)?;

    let policies: Vec<_> = res
        .policies
        .iter()
        .enumerate()
        .map(|(i, p)| {
            json!({
                "policy": p.name(),
                "at_1": at(&res.mean[i], 1), "at_100": at(&res.mean[i], 100), "at_T": at(&res.mean[i], t_max),
                "iterations_to_ts_best": ts_best.and_then(|b| iterations_to_reach(&res.mean[i], b)),
            })
        })
        .collect();
    let b = res.bandwidths;
    let summary = json!({
        "test_objects": res.objects.len(), "trials": res.trials, "iterations": t_max,
        "split": {"prior": res.split.prior.len(), "validation": res.split.validation.len(), "test": res.split.test.len()},
        "bandwidths": {"grasp": b.grasp, "gradient": b.gradient, "shape": b.shape, "fitted": res.fitted.is_some(),
            "log_likelihood": res.fitted.as_ref().map(|f| f.log_likelihood)},
        "within_bandwidths": res.within.as_ref().map(|w| json!({"grasp": w.bandwidths.grasp, "gradient": w.bandwidths.gradient, "log_likelihood": w.log_likelihood})),
        "thompson_best": ts_best,
        "policies": policies,
        "objects": per_object,
        "skipped": res.skipped.iter().map(|(k, w)| json!({"key": k, "why": w})).collect::<Vec<_>>(),
        "seconds": res.seconds,
        "out": args.out.display().to_string(),
    });
    write(&args.out.join("summary.json"), serde_json::to_string_pretty(&summary)?.as_bytes())?;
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

fn write(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    std::fs::write(path, bytes).with_context(|| format!("cannot write {}", path.display()))
}

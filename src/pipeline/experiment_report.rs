//! The experiment's artefacts (DESIGN 2.8): from an [`ExperimentResult`], `convergence.csv`
//! (iteration, policy, mean normalised P_F, standard error), `convergence.svg` and `.png` (like
//! the paper's Fig. 5), `objects.csv` (per test object and policy: normalised P_F at iterations
//! 1, 10, 100, 1000 and T, and the iterations needed to reach the best value Thompson sampling
//! reaches), `objects.svg` and `.png` (small multiples), `summary.json`, and for each shown key
//! its own curves as `object-KEY.svg/.png`. Every front end writes them through [`write`].

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde_json::json;

use super::experiment::{ExperimentResult, Variant, iterations_to_reach};
use crate::planner::Policy;
use crate::viz::plot::{Figure, GridLayout, Series, grid_to_png, grid_to_svg};
use crate::viz::{Rgb, VizError};

/// Why the artefacts could not be written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReportError {
    #[error("cannot write {path}: {source}", path = path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("cannot draw the experiment's figures: {0}")]
    Plot(#[from] VizError),
    #[error("cannot encode the summary: {0}")]
    Json(#[from] serde_json::Error),
}

/// What [`write`] wrote.
#[derive(Debug)]
pub struct Report {
    /// The document also written as `summary.json`.
    pub summary: serde_json::Value,
    /// Shown keys that have no curves (the object was skipped).
    pub unshown: Vec<String>,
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
pub fn at(curve: &[f64], t: usize) -> f64 {
    curve.get(t.min(curve.len()).saturating_sub(1)).copied().unwrap_or(f64::NAN)
}

/// Writes every artefact of `res` into `out` (created if missing), with a figure of its own for
/// each key in `show`.
pub fn write(res: &ExperimentResult, out: &Path, show: &[String]) -> Result<Report, ReportError> {
    std::fs::create_dir_all(out)
        .map_err(|source| ReportError::Io { path: out.to_path_buf(), source })?;
    let t_max = res.iterations;
    let mut unshown = Vec::new();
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
    write_file(&out.join("convergence.csv"), csv.as_bytes())?;
    let title = format!("{} test objects x {} trials", res.objects.len(), res.trials);
    let fig = figure(&title, res, &res.mean, Some(&res.stderr));
    write_file(&out.join("convergence.svg"), fig.to_svg(800, 500)?.as_bytes())?;
    write_file(&out.join("convergence.png"), &fig.to_png(800, 500)?)?;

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
    write_file(&out.join("objects.csv"), ocsv.as_bytes())?;
    for key in show {
        let Some(o) = res.objects.iter().find(|o| &o.key == key) else {
            unshown.push(key.clone());
            continue;
        };
        let f = figure(
            &format!("{} ({})", o.key, o.category.as_deref().unwrap_or("-")),
            res,
            &o.curves,
            None,
        );
        let stem = out.join(format!("object-{}", file_safe(key)));
        write_file(&stem.with_extension("svg"), f.to_svg(640, 420)?.as_bytes())?;
        write_file(&stem.with_extension("png"), &f.to_png(640, 420)?)?;
    }
    // All test objects as small multiples.
    let figs: Vec<Figure> = res
        .objects
        .iter()
        .map(|o| {
            let mut f = figure(&o.key, res, &o.curves, None);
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
    write_file(&out.join("objects.svg"), grid_to_svg(&figs, &layout)?.as_bytes())?;
    write_file(&out.join("objects.png"), &grid_to_png(&figs, &layout)?)?;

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
        "out": out.display().to_string(),
    });
    write_file(&out.join("summary.json"), serde_json::to_string_pretty(&summary)?.as_bytes())?;
    Ok(Report { summary, unshown })
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), ReportError> {
    std::fs::write(path, bytes)
        .map_err(|source| ReportError::Io { path: path.to_path_buf(), source })
}

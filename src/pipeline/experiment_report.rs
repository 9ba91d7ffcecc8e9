//! The experiment's artefacts (DESIGN 2.8): from an [`ExperimentResult`], `convergence.csv`
//! (iteration, policy, mean normalised P_F, standard error), `convergence.svg` and `.png` (like
//! the paper's Fig. 5), `objects.csv` (per test object and policy: normalised P_F at iterations
//! 1, 10, 100, 1000 and T, and the iterations needed to reach the best value Thompson sampling
//! reaches), `objects.svg` and `.png` (small multiples), `summary.json`, and for each shown key
//! its own curves as `object-KEY.svg/.png`. Every front end writes them through [`write`].

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde_json::json;

use super::experiment::{
    ExperimentResult, ObjectResult, Variant, iterations_to_reach, sharing_name,
};
use crate::planner::Policy;
use crate::viz::picture::{GraspMark, PictureOptions, render_picture};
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
        Variant::SharedUpdates => Rgb::GREY,
        // Smaller prior sets in paler greens.
        Variant::PriorSet(n) => {
            let t = ((n.max(1) as f64).log10() / 4.0).clamp(0.0, 1.0);
            let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * t).round() as u8;
            Rgb(mix(170, 20), mix(225, 110), mix(160, 30))
        }
        Variant::BandwidthScale(b) => {
            if f64::from_bits(b) < 1.0 {
                Rgb(23, 190, 207)
            } else {
                Rgb(140, 86, 75)
            }
        }
    }
}

/// A test object's mesh and candidates for the Fig. 7 pictures (the canonical frame the
/// grasps are in).
pub struct PictureMesh {
    pub vertices: Vec<[f64; 3]>,
    pub faces: Vec<[u32; 3]>,
    /// Each candidate's two contacts, in the experiment's candidate order.
    pub contacts: Vec<[[f64; 3]; 2]>,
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

/// Per curve, the figures the report compares with the paper's.
#[derive(Clone, Debug)]
pub struct CurveSummary {
    pub name: String,
    pub at: [f64; 5],
    /// The smallest mean normalised P_F over all iterations.
    pub min: f64,
    /// The first iteration the curve reaches Thompson sampling's best mean value.
    pub to_ts_best: Option<usize>,
    /// The first iteration from which the curve stays within 2% of Thompson's best (a curve
    /// that starts high on its priors and then dips settles only after the dip).
    pub settles: Option<usize>,
    /// Thompson's settling iteration over this curve's (above 1: faster).
    pub speedup: Option<f64>,
    /// The smallest (curve - Thompson) over iterations, in Thompson's standard errors there
    /// (the "never worse than no priors" check wants at least -1).
    pub worst_vs_ts_se: Option<f64>,
}

/// The checkpoints of every table: iterations 1, 10, 100, 1000 and T.
pub fn checkpoints(t_max: usize) -> [usize; 5] {
    [1, 10, 100, 1000, t_max]
}

/// Every curve's [`CurveSummary`].
pub fn curve_summaries(res: &ExperimentResult) -> Vec<CurveSummary> {
    let t_max = res.iterations;
    let ti = res.policies.iter().position(|&p| p == Variant::Plain(Policy::Thompson));
    let ts_best = ti.map(|i| res.mean[i].iter().copied().fold(0.0, f64::max));
    let settle = |m: &[f64]| {
        let target = 0.98 * ts_best?;
        let last_below = m.iter().rposition(|&v| v < target - 1e-12);
        match last_below {
            None => Some(1),
            Some(i) if i + 1 < m.len() => Some(i + 2),
            Some(_) => None,
        }
    };
    let ts_iters = ti.and_then(|i| settle(&res.mean[i]));
    res.policies
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let m = &res.mean[i];
            let to = ts_best.and_then(|b| iterations_to_reach(m, b));
            let settles = settle(m);
            CurveSummary {
                name: p.name(),
                at: checkpoints(t_max).map(|t| at(m, t)),
                min: m.iter().copied().fold(f64::INFINITY, f64::min),
                to_ts_best: to,
                settles,
                speedup: match (ts_iters, settles) {
                    (Some(a), Some(b)) => Some(a as f64 / b as f64),
                    _ => None,
                },
                worst_vs_ts_se: ti.map(|ti| {
                    (0..t_max)
                        .map(|t| (m[t] - res.mean[ti][t]) / res.stderr[ti][t].max(1e-9))
                        .fold(f64::INFINITY, f64::min)
                }),
            }
        })
        .collect()
}

/// Test objects by Dex-Net's gain over Thompson sampling, largest first.
pub fn by_gain(res: &ExperimentResult) -> Vec<&ObjectResult> {
    let mut v: Vec<&ObjectResult> = res.objects.iter().filter(|o| o.gain.is_some()).collect();
    v.sort_by(|a, b| b.gain.unwrap_or(0.0).total_cmp(&a.gain.unwrap_or(0.0)));
    v
}

/// Writes every artefact of `res` into `out` (created if missing), with figures of their own
/// for each key in `show` and for the test objects with the largest and smallest gain: their
/// curves, and a picture per policy of the grasp it predicts best after `pick_at` iterations
/// (the mesh from `meshes`).
pub fn write(
    res: &ExperimentResult,
    out: &Path,
    show: &[String],
    meshes: &dyn Fn(&str) -> Option<PictureMesh>,
) -> Result<Report, ReportError> {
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
    let checkpoints = checkpoints(t_max);
    let mut ocsv = String::from(
        "key,category,nearest_prior,nearest_distance,nearest_same_category,policy,pf_at_1,pf_at_10,pf_at_100,pf_at_1000,pf_at_T,iterations_to_ts_best,gain_over_ts\n",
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
                "{},{},{},{},{},{},{},{},{}",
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
                o.gain.map_or(String::new(), |g| format!("{g:.4}")),
            );
            pols.insert(
                p.name(),
                json!({"at": checkpoints.iter().map(|&t| at(&o.curves[i], t)).collect::<Vec<_>>(),
                    "iterations_to_ts_best": reach,
                    "pick": {"candidate": o.picks[i].0, "pf": o.picks[i].1}}),
            );
        }
        per_object.push(json!({
            "key": o.key, "category": o.category, "candidates": o.candidates, "best_pf": o.best_pf,
            "gain_over_ts": o.gain,
            "nearest": nearest.map(|n| json!({"key": n.0, "distance": n.1, "category": n.2})),
            "neighbors": o.neighbors.iter().map(|n| json!({"key": n.0, "distance": n.1, "category": n.2})).collect::<Vec<_>>(),
            "policies": pols,
        }));
    }
    write_file(&out.join("objects.csv"), ocsv.as_bytes())?;
    let ranked = by_gain(res);
    let extremes: Vec<&ObjectResult> = ranked
        .first()
        .into_iter()
        .chain(ranked.last().filter(|_| ranked.len() > 1))
        .copied()
        .collect();
    let mut drawn: Vec<String> = Vec::new();
    let mut pictures: Vec<(String, String, String)> = Vec::new();
    let wanted: Vec<&str> =
        show.iter().map(String::as_str).chain(extremes.iter().map(|o| o.key.as_str())).collect();
    for key in wanted {
        if drawn.iter().any(|d| d == key) {
            continue;
        }
        let Some(o) = res.objects.iter().find(|o| o.key == key) else {
            unshown.push(key.to_string());
            continue;
        };
        drawn.push(key.to_string());
        let f = figure(
            &format!("{} ({})", o.key, o.category.as_deref().unwrap_or("-")),
            res,
            &o.curves,
            None,
        );
        let stem = format!("object-{}", file_safe(key));
        write_file(&out.join(format!("{stem}.svg")), f.to_svg(640, 420)?.as_bytes())?;
        write_file(&out.join(format!("{stem}.png")), &f.to_png(640, 420)?)?;
        // Fig. 7: each policy's pick after pick_at iterations (first trial).
        if let Some(m) = meshes(key) {
            for (i, p) in res.policies.iter().enumerate() {
                if !matches!(p, Variant::Plain(_)) {
                    continue;
                }
                let (arm, pf) = o.picks[i];
                let Some(c) = m.contacts.get(arm) else { continue };
                let mark = GraspMark::from_contacts(c[0], c[1], pf);
                let opts = PictureOptions {
                    width: 360,
                    height: 300,
                    auto_view: true,
                    score_range: Some((0.0, 1.0)),
                    finger: Some((0.02, 0.008)),
                    ..PictureOptions::default()
                };
                let png = render_picture(&m.vertices, &m.faces, &[mark], &opts)?;
                let name = format!("grasp-{}-{}.png", file_safe(key), p.name());
                write_file(&out.join(&name), &png)?;
                pictures.push((key.to_string(), p.name(), name));
            }
        }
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

    let curves = curve_summaries(res);
    let policies: Vec<_> = curves
        .iter()
        .map(|c| {
            json!({
                "policy": c.name,
                "at_1": c.at[0], "at_10": c.at[1], "at_100": c.at[2], "at_1000": c.at[3], "at_T": c.at[4],
                "min": c.min,
                "iterations_to_ts_best": c.to_ts_best,
                "settles_within_2pct_of_ts_best": c.settles,
                "speedup_over_ts": c.speedup,
                "worst_vs_ts_in_se": c.worst_vs_ts_se,
            })
        })
        .collect();
    let gain_doc = |o: &&ObjectResult| {
        json!({"key": o.key, "category": o.category, "gain_over_ts": o.gain,
            "neighbors": o.neighbors.iter().take(3).map(|n| json!({"key": n.0, "distance": n.1, "category": n.2})).collect::<Vec<_>>()})
    };
    let b = res.bandwidths;
    let summary = json!({
        "test_objects": res.objects.len(), "trials": res.trials, "iterations": t_max,
        "neighbors": res.neighbors,
        "split": {"prior": res.split.prior.len(), "validation": res.split.validation.len(), "test": res.split.test.len()},
        "bandwidths": {"grasp": b.grasp, "gradient": b.gradient, "shape": b.shape, "fitted": res.fitted.is_some(),
            "log_likelihood": res.fitted.as_ref().map(|f| f.log_likelihood)},
        "update_scale": res.sharing.update_scale,
        "prior_cap": res.sharing.prior_cap.is_finite().then_some(res.sharing.prior_cap),
        "update_tuning": res.tuning.as_ref().map(|t| json!({
            "objects": t.objects, "trials": t.trials,
            "chosen": {"update_scale": t.chosen.update_scale, "prior_cap": t.chosen.prior_cap.is_finite().then_some(t.chosen.prior_cap)},
            "scores": t.scores.iter().map(|s| json!({"update_scale": s.sharing.update_scale,
                "prior_cap": s.sharing.prior_cap.is_finite().then_some(s.sharing.prior_cap), "mean_margin": s.mean_margin,
                "worst_margin_se": s.worst_margin_se, "final_margin": s.final_margin})).collect::<Vec<_>>(),
        })),
        "uncertainty": res.uncertainty.map(|u| json!({"sigma_translation": u.sigma_translation,
            "sigma_rotation": u.sigma_rotation, "sigma_friction": u.sigma_friction, "relabelled": true})),
        "prior_sets": res.prior_sets.iter().map(|(a, u)| json!({"asked": a, "used": u})).collect::<Vec<_>>(),
        "within_bandwidths": res.within.as_ref().map(|w| json!({"grasp": w.bandwidths.grasp, "gradient": w.bandwidths.gradient, "log_likelihood": w.log_likelihood})),
        "thompson_best": ts_best,
        "policies": policies,
        "largest_gain": ranked.iter().take(3).map(gain_doc).collect::<Vec<_>>(),
        "smallest_gain": ranked.iter().rev().take(3).map(gain_doc).collect::<Vec<_>>(),
        "pick_at": res.pick_at,
        "pictures": pictures.iter().map(|(k, p, f)| json!({"key": k, "policy": p, "file": f})).collect::<Vec<_>>(),
        "objects": per_object,
        "skipped": res.skipped.iter().map(|(k, w)| json!({"key": k, "why": w})).collect::<Vec<_>>(),
        "seconds": res.seconds,
        "out": out.display().to_string(),
    });
    write_file(&out.join("summary.json"), serde_json::to_string_pretty(&summary)?.as_bytes())?;
    let md = report_md(res, &curves, &ranked, &drawn, &pictures);
    write_file(&out.join("report.md"), md.as_bytes())?;
    Ok(Report { summary, unshown })
}

fn f3(x: f64) -> String {
    if x.is_finite() { format!("{x:.3}") } else { "-".into() }
}

/// `report.md`: each result beside the paper's figure and reading.
fn report_md(
    res: &ExperimentResult,
    curves: &[CurveSummary],
    ranked: &[&ObjectResult],
    drawn: &[String],
    pictures: &[(String, String, String)],
) -> String {
    let mut m = String::new();
    let t_max = res.iterations;
    let b = res.bandwidths;
    let _ = writeln!(
        m,
        "# Convergence study (Dex-Net 1.0, Mahler et al. ICRA 2016, Figs. 1 and 5 to 8)\n"
    );
    let _ = writeln!(
        m,
        "{} test objects x {} trials x {} iterations, M = {} nearest prior objects; split by a stable hash into {} prior, {} validation and {} test objects ({} skipped). Bandwidths C_g {:.4}, C_d {:.4}, C_s {:.4} ({}). {} s.\n",
        res.objects.len(),
        res.trials,
        t_max,
        res.neighbors,
        res.split.prior.len(),
        res.split.validation.len(),
        res.split.test.len(),
        res.skipped.len(),
        b.grasp,
        b.gradient,
        b.shape,
        if res.fitted.is_some() {
            "fitted by likelihood on the validation objects"
        } else {
            "given"
        },
        res.seconds.round()
    );
    match res.uncertainty {
        Some(u) => {
            let _ = writeln!(
                m,
                "Perturbations (sigma_t, sigma_r, sigma_gamma) = ({}, {}, {}): every test candidate was relabelled at this uncertainty in memory (the database keeps its labels), and the bandits sample at it; the priors keep the stored labels.\n",
                u.sigma_translation, u.sigma_rotation, u.sigma_friction
            );
        }
        None => {
            let _ = writeln!(m, "Perturbations: the stored labels' (the quality stage's).\n");
        }
    }
    let _ = writeln!(m, "## Fig. 5: convergence\n\n![convergence](convergence.png)\n");
    let _ = writeln!(
        m,
        "| curve | P_F@1 | @{} | @{} | @{} | @{t_max} | min | first reaches Thompson's best | stays within 2% of it from | speed-up over Thompson | worst vs Thompson (SE) |",
        10.min(t_max),
        100.min(t_max),
        1000.min(t_max)
    );
    let _ = writeln!(m, "|---|---|---|---|---|---|---|---|---|---|---|");
    for c in curves {
        let _ = writeln!(
            m,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            c.name,
            f3(c.at[0]),
            f3(c.at[1]),
            f3(c.at[2]),
            f3(c.at[3]),
            f3(c.at[4]),
            f3(c.min),
            c.to_ts_best.map_or("not reached".into(), |v| v.to_string()),
            c.settles.map_or("never".into(), |v| v.to_string()),
            c.speedup.map_or("-".into(), |v| format!("{v:.2}x")),
            c.worst_vs_ts_se.map_or("-".into(), |v| format!("{v:.2}")),
        );
    }
    let _ = writeln!(
        m,
        "\n**The paper's Fig. 5:** with 10,000 prior objects the Dex-Net policy reaches the best normalised P_F Thompson sampling reaches in about half the iterations (about 2x), with 1,000 prior objects less so, and its mean never falls below about 90% of the best after the first iterations; uniform allocation is slowest.\n"
    );
    if !res.prior_sets.is_empty() {
        let sizes: Vec<String> = res
            .prior_sets
            .iter()
            .map(|(a, u)| if a == u { a.to_string() } else { format!("{a} (only {u} exist)") })
            .collect();
        let _ = writeln!(
            m,
            "Nested prior sets (the first n prior objects by a stable hash, each inside the next): {}; `dexnet` uses all {} prior objects.\n",
            sizes.join(", "),
            res.split.prior.len()
        );
    }
    // Never worse than no priors.
    let _ = writeln!(m, "## Never worse than no priors\n");
    let _ = writeln!(
        m,
        "Requirement: at every iteration the Dex-Net policy's mean is at least Thompson sampling's minus one standard error (worst vs Thompson at least -1 SE above). Two numbers say how far evidence spreads beyond the paper's model: the update scale (C_g and C_d of the kernel that spreads each sample to the other candidates, as a multiple of the fitted ones; the priors keep the fitted kernel) and the prior cap (the most pseudo-observations one arm's prior may hold, its mean kept). Here: {}.\n",
        match &res.tuning {
            Some(t) => format!(
                "{}, chosen on {} validation objects x {} trials (never the test objects)",
                sharing_name(&t.chosen),
                t.objects,
                t.trials
            ),
            None => format!("{} (given)", sharing_name(&res.sharing)),
        }
    );
    if let Some(t) = &res.tuning {
        let _ = writeln!(
            m,
            "| update scale / prior cap | mean margin over Thompson (log-spaced iterations) | worst margin (Thompson SE) | final margin |\n|---|---|---|---|"
        );
        for s in &t.scores {
            let _ = writeln!(
                m,
                "| {}{} | {:+.4} | {:.2} | {:+.4} |",
                sharing_name(&s.sharing),
                if s.sharing == t.chosen { " (chosen)" } else { "" },
                s.mean_margin,
                s.worst_margin_se,
                s.final_margin
            );
        }
        let _ = writeln!(
            m,
            "\nA setting qualifies when its worst margin is at least -1; of those the largest mean margin wins (none qualifies: the best worst margin). Scale 1 with no cap is the paper's model and the behaviour before tuning (`dexnet-shared-updates` in an ablation run); scale 0 with no cap shares nothing between candidates (`dexnet-priors-only`).\n"
        );
    }
    // Per object.
    let _ = writeln!(m, "## Figs. 6 and 1: the objects that gain most and least\n");
    let _ = writeln!(
        m,
        "Gain: the mean over log-spaced iterations of the Dex-Net curve minus Thompson sampling's, per object.\n"
    );
    let _ = writeln!(
        m,
        "| object | category | gain | nearest prior objects (distance, category) |\n|---|---|---|---|"
    );
    let mut rows: Vec<&&ObjectResult> = ranked.iter().take(3).collect();
    for o in ranked.iter().rev().take(3).collect::<Vec<_>>().into_iter().rev() {
        if !rows.iter().any(|r| r.key == o.key) {
            rows.push(o);
        }
    }
    for o in rows {
        let n: Vec<String> = o
            .neighbors
            .iter()
            .take(3)
            .map(|n| format!("{} ({:.3}, {})", n.0, n.1, n.2.as_deref().unwrap_or("-")))
            .collect();
        let _ = writeln!(
            m,
            "| {} | {} | {:+.3} | {} |",
            o.key,
            o.category.as_deref().unwrap_or("-"),
            o.gain.unwrap_or(f64::NAN),
            n.join("; ")
        );
    }
    let _ = writeln!(
        m,
        "\n**The paper's Figs. 1 and 6:** the objects that gain most have near neighbours of the same kind among the prior objects; those that gain least have none close (their nearest neighbours share little geometry).\n"
    );
    for key in drawn {
        let stem = format!("object-{}", file_safe(key));
        let _ = writeln!(m, "![{key}]({stem}.png)\n");
        let pics: Vec<String> = pictures
            .iter()
            .filter(|p| &p.0 == key)
            .map(|p| format!("![{} after {} iterations]({})", p.1, res.pick_at, p.2))
            .collect();
        if !pics.is_empty() {
            let _ = writeln!(
                m,
                "Fig. 7: the grasp each policy predicts best after {} iterations (first trial), coloured by its P_F: {}\n",
                res.pick_at,
                pics.join(" ")
            );
        }
    }
    if res.policies.iter().any(|p| matches!(p, Variant::BandwidthScale(_)))
        || res.uncertainty.is_some()
    {
        let _ = writeln!(
            m,
            "## Fig. 8: sensitivity\n\n**The paper's reading:** kernels far too wide fall towards uniform allocation (the priors and updates blur every grasp together), narrow ones converge more slowly (little is shared), and a lower or higher uncertainty shifts every method's curve but not Dex-Net's speed-up. Bandwidth-scaled curves above are `dexnet-bandwidth-xS` (every bandwidth times S, priors and updates).\n"
        );
    }
    m
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), ReportError> {
    std::fs::write(path, bytes)
        .map_err(|source| ReportError::Io { path: path.to_path_buf(), source })
}

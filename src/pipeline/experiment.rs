//! The paper's convergence study (DESIGN 2.8): split the dataset by a stable hash into prior,
//! validation and test objects; fit the kernel bandwidths on the validation objects (priors from
//! the prior objects only); run every policy on every test object for `trials` seeded runs; and
//! report, per iteration, the mean normalised P_F (stored P_F of the predicted best arm over the
//! highest stored P_F among the candidates) with its standard error.
//!
//! Every run draws from streams keyed by (seed, object content, policy, trial), and results are
//! gathered in a fixed order, so the numbers do not depend on the thread count.

use std::sync::Arc;

use rayon::prelude::*;

use super::Progress;
use super::options::object_rng;
use super::plan::{self, PlanObject, PlanSetupError, run_rngs};
use super::similar::Similarity;
use crate::planner::Policy;
use crate::planner::fit::{FitOptions, ValidationObject, fit_bandwidths};
use crate::planner::kernel::{Bandwidths, PriorDistances};
use crate::planner::{ArmModel, Sharing};
use crate::quality::robust::{self, RobustParams, Uncertainty};
use crate::sdf::SdfView;
use crate::store::{ReadTx, Store};

/// One curve of the study: a policy, or a variant of the Dex-Net policy.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Variant {
    /// Uniform allocation, Thompson sampling, or Dex-Net with every prior object and the update
    /// scale chosen on the validation objects ([`tune_update_scale`]).
    Plain(Policy),
    /// Dex-Net's priors from similar objects, each arm updated on its own (update scale 0):
    /// tells the priors' effect apart from the sharing of evidence between candidates.
    PriorsOnly,
    /// Dex-Net with a second kernel for sharing evidence between one object's candidates,
    /// fitted on the validation objects by predicting half of each object's stored labels from
    /// the other half ([`fit_within`]); priors still use the cross-object kernel.
    WithinKernel,
    /// Dex-Net as it was before the update scale was tuned: evidence shared through the prior
    /// kernel itself (update scale 1).
    SharedUpdates,
    /// Dex-Net with priors from the first `n` objects of the nested prior sets
    /// ([`nested_prior_sets`]) only (the paper's Fig. 5 curves by prior-set size).
    PriorSet(usize),
    /// Dex-Net with every bandwidth multiplied by a factor (the `f64`'s bits; the paper's Fig. 8
    /// lower and higher bandwidths).
    BandwidthScale(u64),
}

impl Variant {
    /// The curve's name in every table and plot.
    pub fn name(self) -> String {
        match self {
            Variant::Plain(p) => p.name().to_string(),
            Variant::PriorsOnly => "dexnet-priors-only".into(),
            Variant::WithinKernel => "dexnet-within-kernel".into(),
            Variant::SharedUpdates => "dexnet-shared-updates".into(),
            Variant::PriorSet(n) => format!("dexnet-{n}-priors"),
            Variant::BandwidthScale(b) => format!("dexnet-bandwidth-x{}", f64::from_bits(b)),
        }
    }

    /// Dex-Net with bandwidths times `scale`.
    pub fn bandwidth_scale(scale: f64) -> Variant {
        Variant::BandwidthScale(scale.to_bits())
    }

    fn uses_dexnet(self) -> bool {
        !matches!(self, Variant::Plain(Policy::Uniform | Policy::Thompson))
    }
}

/// The update scales [`tune_update_scale`] tries (multiples of the fitted `C_g` and `C_d`).
pub const UPDATE_SCALES: [f64; 4] = [0.0, 0.125, 0.5, 1.0];
/// The prior caps it tries (pseudo-observations per arm; infinity: none).
pub const PRIOR_CAPS: [f64; 3] = [f64::INFINITY, 16.0, 4.0];

/// Every [`Sharing`] [`tune_update_scale`] tries: each scale with each cap, the paper's first.
pub fn sharing_grid() -> Vec<Sharing> {
    let mut v = vec![Sharing::PAPER];
    for &prior_cap in &PRIOR_CAPS {
        for &update_scale in &UPDATE_SCALES {
            let s = Sharing { update_scale, prior_cap };
            if s != Sharing::PAPER {
                v.push(s);
            }
        }
    }
    v
}

/// `S / cap C` for tables.
pub fn sharing_name(s: &Sharing) -> String {
    if s.prior_cap.is_finite() {
        format!("{} / cap {}", s.update_scale, s.prior_cap)
    } else {
        format!("{} / no cap", s.update_scale)
    }
}

/// The perturbation levels of the paper's Fig. 8: `(sigma_t, sigma_r, sigma_gamma)`.
pub fn uncertainty_preset(name: &str) -> Option<Option<Uncertainty>> {
    let u = |t, r, f| Uncertainty { sigma_translation: t, sigma_rotation: r, sigma_friction: f };
    match name.trim().to_ascii_lowercase().as_str() {
        "low" => Some(Some(u(0.0025, 0.05, 0.05))),
        "high" => Some(Some(u(0.01, 0.2, 0.2))),
        "default" | "stored" => Some(None),
        _ => None,
    }
}

/// The experiment's settings; the defaults are the paper's.
#[derive(Clone, Debug)]
pub struct ExperimentOptions {
    /// Test objects.
    pub test: usize,
    /// Validation objects for the bandwidth fit.
    pub validation: usize,
    pub trials: usize,
    pub iterations: usize,
    /// M: nearest prior objects whose grasps give the priors.
    pub neighbors: usize,
    pub seed: u64,
    /// Bandwidths to use instead of fitting them.
    pub bandwidths: Option<Bandwidths>,
    /// How the Dex-Net policy shares evidence; `None`: chosen by [`tune_update_scale`].
    pub sharing: Option<Sharing>,
    /// Validation objects and trials per object [`tune_update_scale`] runs.
    pub tune_objects: usize,
    pub tune_trials: usize,
    /// The perturbations the test objects' candidates are relabelled at (in memory; the
    /// database keeps its labels), and the bandit samples at; `None`: the stored labels.
    pub uncertainty: Option<Uncertainty>,
    pub policies: Vec<Variant>,
    /// Sizes of the nested prior sets, each run as a `PriorSet` curve beside the policies (a
    /// size at or above the number of prior objects is the `dexnet` curve itself).
    pub prior_sizes: Vec<usize>,
    /// The iteration after which each policy's predicted best grasp is recorded (Fig. 7).
    pub pick_at: usize,
}

impl Default for ExperimentOptions {
    fn default() -> Self {
        ExperimentOptions {
            test: 20,
            validation: 20,
            trials: 25,
            iterations: 2000,
            neighbors: 10,
            seed: 0,
            bandwidths: None,
            sharing: None,
            tune_objects: 50,
            tune_trials: 5,
            uncertainty: None,
            policies: Policy::ALL.into_iter().map(Variant::Plain).collect(),
            prior_sizes: Vec::new(),
            pick_at: 100,
        }
    }
}

/// Which objects play which part.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Split {
    pub prior: Vec<String>,
    pub validation: Vec<String>,
    pub test: Vec<String>,
}

/// The stable split: keys ordered by BLAKE3 of `"dexnet split v1\0" + key`; the first `test` are
/// test objects, the next `validation` validation objects, the rest priors. Adding objects to the
/// dataset moves an object between parts only if it is pushed past a boundary.
pub fn split(keys: &[String], test: usize, validation: usize) -> Split {
    let mut ranked: Vec<(blake3::Hash, &String)> = keys
        .iter()
        .map(|k| {
            let mut h = blake3::Hasher::new();
            h.update(b"dexnet split v1\0");
            h.update(k.as_bytes());
            (h.finalize(), k)
        })
        .collect();
    ranked.sort_by(|a, b| a.0.as_bytes().cmp(b.0.as_bytes()).then(a.1.cmp(b.1)));
    let mut s = Split::default();
    for (i, (_, k)) in ranked.into_iter().enumerate() {
        let part = if i < test {
            &mut s.test
        } else if i < test + validation {
            &mut s.validation
        } else {
            &mut s.prior
        };
        part.push(k.clone());
    }
    s
}

/// The nested prior sets of the paper's Fig. 5: `prior` ranked by BLAKE3 of
/// `"dexnet priors v1\0" + key`, and for each size `n` the first `n` (so every smaller set lies
/// inside every larger one). Returns, per size, the set and its actual size (at most
/// `prior.len()`).
pub fn nested_prior_sets(
    prior: &[String],
    sizes: &[usize],
) -> Vec<(std::collections::HashSet<String>, usize)> {
    let mut ranked: Vec<(blake3::Hash, &String)> = prior
        .iter()
        .map(|k| {
            let mut h = blake3::Hasher::new();
            h.update(b"dexnet priors v1\0");
            h.update(k.as_bytes());
            (h.finalize(), k)
        })
        .collect();
    ranked.sort_by(|a, b| a.0.as_bytes().cmp(b.0.as_bytes()).then(a.1.cmp(b.1)));
    sizes
        .iter()
        .map(|&n| {
            let n = n.min(ranked.len());
            (ranked[..n].iter().map(|(_, k)| (*k).clone()).collect(), n)
        })
        .collect()
}

/// One test object's outcome.
#[derive(Clone, Debug)]
pub struct ObjectResult {
    pub key: String,
    pub category: Option<String>,
    pub candidates: usize,
    /// The highest P_F among the candidates (the normalisation).
    pub best_pf: f64,
    /// The prior objects used, nearest first, with their distance and category.
    pub neighbors: Vec<(String, f32, Option<String>)>,
    /// Per policy (in `ExperimentOptions::policies` order), the mean normalised P_F over trials
    /// after each iteration.
    pub curves: Vec<Vec<f64>>,
    /// Per policy, the candidate (index into the object's grasps) its first trial predicts as
    /// best after `pick_at` iterations, with that candidate's P_F (Fig. 7).
    pub picks: Vec<(usize, f64)>,
    /// Dex-Net's gain over Thompson sampling: the mean, over log-spaced iterations, of the
    /// difference of their curves (`None` unless both ran).
    pub gain: Option<f64>,
}

/// One [`Sharing`] tried by [`tune_update_scale`], scored on the validation objects.
#[derive(Clone, Debug, PartialEq)]
pub struct ScaleScore {
    pub sharing: Sharing,
    /// Mean over log-spaced iterations of Dex-Net's curve minus Thompson sampling's.
    pub mean_margin: f64,
    /// The smallest margin over all iterations, in units of Thompson's standard error there
    /// (at least -1 is the "never worse than no priors" requirement).
    pub worst_margin_se: f64,
    /// The margin after the last iteration.
    pub final_margin: f64,
}

/// How the update scale was chosen.
#[derive(Clone, Debug, PartialEq)]
pub struct Tuning {
    pub objects: usize,
    pub trials: usize,
    pub scores: Vec<ScaleScore>,
    pub chosen: Sharing,
}

/// The whole study.
#[derive(Clone, Debug)]
pub struct ExperimentResult {
    pub split: Split,
    pub bandwidths: Bandwidths,
    /// Whether the bandwidths were fitted in this run (else given or stored).
    pub fitted: Option<crate::planner::fit::Fit>,
    /// The within-object bandwidths, when the `WithinKernel` variant ran.
    pub within: Option<crate::planner::fit::Fit>,
    /// How the Dex-Net policy shared evidence, and how it was chosen (`None`: given).
    pub sharing: Sharing,
    pub tuning: Option<Tuning>,
    /// The perturbations the test candidates were relabelled at (`None`: stored labels).
    pub uncertainty: Option<Uncertainty>,
    pub policies: Vec<Variant>,
    /// Per `PriorSet` variant: the size asked for and the size used.
    pub prior_sets: Vec<(usize, usize)>,
    pub iterations: usize,
    pub trials: usize,
    pub neighbors: usize,
    pub pick_at: usize,
    /// Per policy: mean normalised P_F after each iteration, over every test object and trial.
    pub mean: Vec<Vec<f64>>,
    /// Per policy: its standard error (sample standard deviation over runs / sqrt(runs)).
    pub stderr: Vec<Vec<f64>>,
    pub objects: Vec<ObjectResult>,
    /// Test objects left out, with why.
    pub skipped: Vec<(String, String)>,
    pub seconds: f64,
}

/// Eligible objects: indexed, with labelled grasps. Returns their keys in order.
fn eligible(r: &ReadTx, sim: &Similarity) -> Result<Vec<String>, PlanSetupError> {
    let mut keys = Vec::new();
    for k in &sim.record.keys {
        if let Ok(Some(set)) = r.grasps(k)
            && set.quality.is_some()
            && !set.grasps.is_empty()
        {
            keys.push(k.clone());
        }
    }
    keys.sort();
    Ok(keys)
}

fn load(r: &ReadTx, sim: &Similarity, key: &str) -> Result<PlanObject, PlanSetupError> {
    plan::load_object(r, key, sim.embedding_of(key).map(<[f32]>::to_vec).unwrap_or_default())
}

/// Fits the bandwidths on the validation objects (priors from the prior objects only).
pub fn fit(
    store: &Store,
    split: &Split,
    neighbors: usize,
    progress: &dyn Progress,
) -> Result<crate::planner::fit::Fit, PlanSetupError> {
    let r = store.read()?;
    let sim = Similarity::load(&r, &store.path().display().to_string()).map_err(query_error)?;
    let prior: std::collections::HashSet<&str> = split.prior.iter().map(String::as_str).collect();
    let mut objects = Vec::new();
    progress.start("fitting", split.validation.len() as u64);
    for key in &split.validation {
        progress.advance(1);
        let obj = load(&r, &sim, key)?;
        let Some(counts) = obj.counts.clone() else { continue };
        let priors = plan::priors(&r, &sim, &obj.features.embedding, neighbors, Some(key), &|k| {
            prior.contains(k)
        })?;
        objects.push(ValidationObject {
            features: obj.features,
            counts,
            priors: priors.into_iter().map(|p| p.2).collect(),
        });
    }
    let fit = fit_bandwidths(&objects, &FitOptions::default());
    progress.finish();
    Ok(fit?)
}

/// Stores the fitted bandwidths and the update scale: `dexnet plan`'s defaults from now on.
pub fn store_fit(
    store: &Store,
    fit: &crate::planner::fit::Fit,
    sharing: Sharing,
    tuned: bool,
    split: &Split,
    neighbors: usize,
) -> Result<(), PlanSetupError> {
    let b = fit.bandwidths;
    let doc = serde_json::json!({
        "grasp": b.grasp, "gradient": b.gradient, "shape": b.shape,
        "log_likelihood": fit.log_likelihood,
        "validation_objects": split.validation.len(),
        "neighbors": neighbors,
        "update_scale": sharing.update_scale,
        "prior_cap": sharing.prior_cap.is_finite().then_some(sharing.prior_cap),
        "sharing_chosen_by": if tuned { "the bandit's outcome on the validation objects" } else { "given" },
    });
    let mut tx = store.write()?;
    tx.set_meta_str(plan::BANDWIDTHS_KEY, &doc.to_string())?;
    tx.commit()?;
    Ok(())
}

fn query_error(e: super::similar::QueryError) -> PlanSetupError {
    match e {
        super::similar::QueryError::Store(s) => PlanSetupError::Store(s),
        other => PlanSetupError::Store(crate::store::StoreError::corrupt(
            "similarity",
            crate::store::tables::SIMILARITY_KEY,
            other,
        )),
    }
}

/// The split [`run`] will use: of the indexed objects with labelled grasps.
pub fn dataset_split(store: &Store, opts: &ExperimentOptions) -> Result<Split, PlanSetupError> {
    let r = store.read()?;
    let sim = Similarity::load(&r, &store.path().display().to_string()).map_err(query_error)?;
    Ok(split(&eligible(&r, &sim)?, opts.test, opts.validation))
}

/// Bandwidths for sharing evidence between one object's candidates: on each validation object,
/// the grasps with even ids are predicted from those with odd ids (their stored P_F as one
/// pseudo-observation each, as priors are), by the same beta-binomial likelihood as the
/// cross-object fit. The shape term compares an object with itself, so `C_s` stays unfitted.
pub fn fit_within(
    store: &Store,
    split: &Split,
) -> Result<crate::planner::fit::Fit, PlanSetupError> {
    use crate::planner::kernel::{ObjectFeatures, PriorObject};
    let r = store.read()?;
    let sim = Similarity::load(&r, &store.path().display().to_string()).map_err(query_error)?;
    let mut objects = Vec::new();
    for key in &split.validation {
        let obj = load(&r, &sim, key)?;
        let Some(counts) = obj.counts.clone() else { continue };
        let mut target = (
            ObjectFeatures { embedding: obj.features.embedding.clone(), grasps: Vec::new() },
            Vec::new(),
        );
        let mut source = PriorObject {
            features: ObjectFeatures {
                embedding: obj.features.embedding.clone(),
                grasps: Vec::new(),
            },
            pf: Vec::new(),
        };
        for (i, g) in obj.features.grasps.iter().enumerate() {
            let (z, n) = counts[i];
            if !obj.valid[i] || n == 0 {
                continue;
            }
            if obj.grasps[i].id % 2 == 0 {
                target.0.grasps.push(g.clone());
                target.1.push((z, n));
            } else {
                source.features.grasps.push(g.clone());
                source.pf.push(z as f64 / n as f64);
            }
        }
        if !target.1.is_empty() && !source.pf.is_empty() {
            objects.push(ValidationObject {
                features: target.0,
                counts: target.1,
                priors: vec![source],
            });
        }
    }
    Ok(fit_bandwidths(&objects, &FitOptions::default())?)
}

/// 1-based iterations spaced evenly in log(t) from 1 to `t_max` (at most 50, distinct): the
/// grid the gains and margins average over, so early and late iterations weigh as they do on
/// the log-scaled plots.
pub fn log_grid(t_max: usize) -> Vec<usize> {
    let mut out: Vec<usize> = (0..50)
        .map(|i| ((t_max.max(1) as f64).powf(i as f64 / 49.0)).round() as usize)
        .map(|t| t.clamp(1, t_max.max(1)))
        .collect();
    out.dedup();
    out
}

fn mean_on_grid(diff: impl Fn(usize) -> f64, grid: &[usize]) -> f64 {
    grid.iter().map(|&t| diff(t - 1)).sum::<f64>() / grid.len().max(1) as f64
}

/// Per iteration, the mean over `runs` runs and its standard error (sample standard deviation
/// over runs / sqrt(runs); 0 for fewer than two runs), from the sums and sums of squares.
fn mean_and_stderr(sum: &[f64], sum_sq: &[f64], runs: usize) -> (Vec<f64>, Vec<f64>) {
    let n = runs.max(1) as f64;
    sum.iter()
        .zip(sum_sq)
        .map(|(s, q)| {
            let m = s / n;
            if runs < 2 {
                return (m, 0.0);
            }
            let var = ((q - n * m * m) / (n - 1.0)).max(0.0);
            (m, (var / n).sqrt())
        })
        .unzip()
}

/// A test or validation object ready to run: its planning inputs, the P_F values its
/// normalised curves are measured against, and the sampling parameters.
struct Prepared {
    obj: PlanObject,
    pf: Vec<f64>,
    best_pf: f64,
    params: RobustParams,
}

/// Loads `key` and, when `uncertainty` is given, relabels its candidates at that uncertainty
/// (the stored number of samples per grasp, on streams of their own). `Ok(Err(why))`: the
/// object cannot be run.
fn prepare(
    r: &ReadTx,
    sim: &Similarity,
    key: &str,
    view: &SdfView<'_, [f32]>,
    uncertainty: Option<Uncertainty>,
    seed: u64,
) -> Result<Result<Prepared, String>, PlanSetupError> {
    let obj = load(r, sim, key)?;
    let torque = obj.quality.as_ref().map_or(1.0, |q| q.torque_scale);
    let mut params =
        plan::robust_params(obj.quality.as_ref(), torque, crate::grasp::Gripper::default());
    let pf = match uncertainty {
        None => obj.pf().unwrap_or_default(),
        Some(u) => {
            params.uncertainty = u;
            let samples = obj.quality.as_ref().map_or(500, |q| q.samples.max(1)) as usize;
            let p = RobustParams { samples, ..params };
            obj.grasps
                .par_iter()
                .map(|g| {
                    let grasp = crate::grasp::Grasp {
                        center: crate::math::Point3::from(g.center),
                        axis: crate::math::Vector3::from(g.axis),
                    };
                    let mut rng =
                        object_rng(seed, &obj.content_hash, "experiment/relabel", u64::from(g.id));
                    let (z, n) = robust::robust_closure(view, &grasp, &p, &mut rng);
                    z as f64 / n.max(1) as f64
                })
                .collect()
        }
    };
    let best_pf = pf.iter().copied().fold(0.0, f64::max);
    if pf.is_empty() || best_pf.is_nan() || best_pf <= 0.0 {
        return Ok(Err("no candidate has a positive P_F".to_string()));
    }
    Ok(Ok(Prepared { obj, pf, best_pf, params }))
}

/// One run to make: a name for its random streams, the policy and its model.
struct Task {
    trial: usize,
    slot: usize,
    stream: String,
    policy: Policy,
    model: Arc<ArmModel>,
}

/// Runs every task on `view` in parallel; returns each run's normalised curve and the arm it
/// predicts best after `pick_at` iterations.
fn run_tasks(
    view: &SdfView<'_, [f32]>,
    p: &Prepared,
    tasks: &[Task],
    seed: u64,
    t_max: usize,
    pick_at: usize,
) -> Vec<(Vec<f64>, usize)> {
    tasks
        .par_iter()
        .map(|task| {
            let (choices, samples) = run_rngs(seed, &p.obj.content_hash, &task.stream);
            let mut reward = plan::ClosureReward::new(view, &p.obj.grasps, p.params, samples);
            let mut curve = Vec::with_capacity(t_max);
            let mut pick = 0;
            plan::run_plan(
                task.policy,
                task.model.clone(),
                choices,
                &mut reward,
                t_max,
                |t, pl| {
                    let best = pl.best().arm;
                    curve.push(p.pf[best] / p.best_pf);
                    if t + 1 == pick_at.clamp(1, t_max) {
                        pick = best;
                    }
                },
            );
            (curve, pick)
        })
        .collect()
}

/// Chooses how the Dex-Net policy shares evidence ([`Sharing`]) by the bandit's own outcome on
/// validation objects: on each of (at most) `tune_objects` validation objects, with priors from
/// the prior objects and the given bandwidths, runs Thompson sampling and Dex-Net with every
/// setting of [`sharing_grid`] for `tune_trials` trials. A setting qualifies when its mean curve
/// never falls more than one of Thompson's standard errors below Thompson's; of those, the one
/// with the largest mean margin over log-spaced iterations wins (none qualifies: the best worst
/// margin). The test objects are never looked at.
pub fn tune_update_scale(
    store: &Store,
    split: &Split,
    bw: &Bandwidths,
    opts: &ExperimentOptions,
    progress: &dyn Progress,
) -> Result<Tuning, PlanSetupError> {
    let r = store.read()?;
    let sim = Similarity::load(&r, &store.path().display().to_string()).map_err(query_error)?;
    let prior: std::collections::HashSet<&str> = split.prior.iter().map(String::as_str).collect();
    let sdfs = r.sdfs()?;
    let t_max = opts.iterations;
    let trials = opts.tune_trials.max(1);
    let grid_sharing = sharing_grid();
    let ns = grid_sharing.len();
    // Slot 0 is Thompson sampling, slot 1 + i scale i.
    let mut sum = vec![vec![0.0f64; t_max]; ns + 1];
    let mut sum_sq = vec![0.0f64; t_max];
    let mut runs = 0usize;
    let mut objects = 0usize;
    let chosen_keys: Vec<&String> = split.validation.iter().take(opts.tune_objects).collect();
    progress.start("tuning updates", chosen_keys.len() as u64);
    for key in chosen_keys {
        progress.advance(1);
        let Some(guard) = sdfs.get(key)? else { continue };
        let grid = guard.grid()?;
        let view = &grid.view();
        let p = match prepare(&r, &sim, key, view, None, opts.seed)? {
            Ok(p) => p,
            Err(_) => continue,
        };
        let priors =
            plan::priors(&r, &sim, &p.obj.features.embedding, opts.neighbors, Some(key), &|k| {
                prior.contains(k)
            })?;
        let prior_objects: Vec<_> = priors.into_iter().map(|x| x.2).collect();
        let independent = Arc::new(ArmModel::independent(p.obj.grasps.len())?);
        let mut tasks = Vec::new();
        let mut models = vec![independent];
        let dist = PriorDistances::new(&p.obj.features, &prior_objects)?;
        for &s in &grid_sharing {
            models.push(Arc::new(ArmModel::from_distances(&p.obj.features, &dist, bw, s)?));
        }
        for trial in 0..trials {
            for (slot, model) in models.iter().enumerate() {
                let (policy, stream) = if slot == 0 {
                    (Policy::Thompson, format!("tune/thompson/{trial}"))
                } else {
                    let s = grid_sharing[slot - 1];
                    (
                        Policy::Dexnet,
                        format!("tune/dexnet-{}-{}/{trial}", s.update_scale, s.prior_cap),
                    )
                };
                tasks.push(Task { trial, slot, stream, policy, model: model.clone() });
            }
        }
        let out = run_tasks(view, &p, &tasks, opts.seed, t_max, 1);
        for (task, (curve, _)) in tasks.iter().zip(&out) {
            for (t, &v) in curve.iter().enumerate() {
                sum[task.slot][t] += v;
                if task.slot == 0 {
                    sum_sq[t] += v * v;
                }
            }
        }
        runs += trials;
        objects += 1;
    }
    progress.finish();
    if objects == 0 {
        return Err(PlanSetupError::Plan(crate::planner::PlanError::NoValidationData));
    }
    let n = runs as f64;
    let (ts, ts_se) = mean_and_stderr(&sum[0], &sum_sq, runs);
    let grid = log_grid(t_max);
    let scores: Vec<ScaleScore> = grid_sharing
        .iter()
        .enumerate()
        .map(|(i, &sharing)| {
            let m: Vec<f64> = sum[i + 1].iter().map(|x| x / n).collect();
            let worst = (0..t_max)
                .map(|t| (m[t] - ts[t]) / ts_se[t].max(1e-9))
                .fold(f64::INFINITY, f64::min);
            ScaleScore {
                sharing,
                mean_margin: mean_on_grid(|t| m[t] - ts[t], &grid),
                worst_margin_se: worst,
                final_margin: m[t_max - 1] - ts[t_max - 1],
            }
        })
        .collect();
    let qualifying = scores.iter().filter(|s| s.worst_margin_se >= -1.0);
    let best = qualifying
        .max_by(|a, b| a.mean_margin.total_cmp(&b.mean_margin))
        .or_else(|| scores.iter().max_by(|a, b| a.worst_margin_se.total_cmp(&b.worst_margin_se)))
        .map_or(Sharing::PAPER, |s| s.sharing);
    Ok(Tuning { objects, trials, scores, chosen: best })
}

/// The paper's priors with no sharing of evidence between candidates.
const PRIORS_ONLY: Sharing = Sharing { update_scale: 0.0, prior_cap: f64::INFINITY };

/// Runs the study. `store` must be writable when the bandwidths are to be fitted.
pub fn run(
    store: &Store,
    opts: &ExperimentOptions,
    progress: &dyn Progress,
) -> Result<ExperimentResult, PlanSetupError> {
    let start = std::time::Instant::now();
    let split = dataset_split(store, opts)?;
    let (bandwidths, fitted) = match opts.bandwidths {
        Some(b) => (b, None),
        None => {
            let f = fit(store, &split, opts.neighbors, progress)?;
            (f.bandwidths, Some(f))
        }
    };
    bandwidths.validate()?;
    let tuning = match opts.sharing {
        Some(_) => None,
        None => Some(tune_update_scale(store, &split, &bandwidths, opts, progress)?),
    };
    let sharing = opts.sharing.or(tuning.as_ref().map(|t| t.chosen)).unwrap_or(Sharing::PAPER);
    sharing.validate()?;
    if let Some(f) = &fitted {
        store_fit(store, f, sharing, tuning.is_some(), &split, opts.neighbors)?;
    }
    let within = if opts.policies.contains(&Variant::WithinKernel) {
        Some(fit_within(store, &split)?)
    } else {
        None
    };
    // The policies, with a PriorSet curve for each size smaller than the whole prior set.
    let prior_sizes = &opts.prior_sizes;
    let sets = nested_prior_sets(&split.prior, prior_sizes);
    let mut policies = opts.policies.clone();
    let mut set_of = std::collections::HashMap::new();
    let mut prior_sets = Vec::new();
    for (&asked, (set, used)) in prior_sizes.iter().zip(sets) {
        prior_sets.push((asked, used));
        if used < split.prior.len() && !set_of.contains_key(&used) {
            policies.push(Variant::PriorSet(used));
            set_of.insert(used, set);
        }
    }
    let r = store.read()?;
    let sim = Similarity::load(&r, &store.path().display().to_string()).map_err(query_error)?;
    let prior: std::collections::HashSet<&str> = split.prior.iter().map(String::as_str).collect();
    let sdfs = r.sdfs()?;
    let np = policies.len();
    let t_max = opts.iterations;
    // Sums over runs per policy and iteration, gathered object by object in split order.
    let mut sum = vec![vec![0.0f64; t_max]; np];
    let mut sum_sq = vec![vec![0.0f64; t_max]; np];
    let mut runs = 0usize;
    let mut objects = Vec::new();
    let mut skipped = Vec::new();
    let ti = policies.iter().position(|&p| p == Variant::Plain(Policy::Thompson));
    let di = policies.iter().position(|&p| p == Variant::Plain(Policy::Dexnet));
    let grid = log_grid(t_max);
    progress.start("experiment", split.test.len() as u64);
    for key in &split.test {
        progress.advance(1);
        let Some(guard) = sdfs.get(key)? else {
            skipped.push((key.clone(), "no sdf".to_string()));
            continue;
        };
        let grid_values = guard.grid()?;
        let view = &grid_values.view();
        let p = match prepare(&r, &sim, key, view, opts.uncertainty, opts.seed)? {
            Ok(p) => p,
            Err(why) => {
                skipped.push((key.clone(), why));
                continue;
            }
        };
        let features = &p.obj.features;
        let priors_where = |allow: &dyn Fn(&str) -> bool| {
            plan::priors(&r, &sim, &features.embedding, opts.neighbors, Some(key), allow)
        };
        let priors = priors_where(&|k| prior.contains(k))?;
        let neighbors: Vec<(String, f32, Option<String>)> = priors
            .iter()
            .map(|(k, d, _)| (k.clone(), *d, r.object(k).ok().flatten().and_then(|o| o.category)))
            .collect();
        let prior_objects: Vec<_> = priors.into_iter().map(|p| p.2).collect();
        let independent = Arc::new(ArmModel::independent(p.obj.grasps.len())?);
        // The candidate-prior distances once; every model of the full prior set is made from them.
        let full = PriorDistances::new(features, &prior_objects)?;
        let dexnet = |bw: &Bandwidths, d: &PriorDistances, s: Sharing| {
            ArmModel::from_distances(features, d, bw, s).map(Arc::new)
        };
        let mut models = Vec::with_capacity(np);
        for &v in &policies {
            let m = match v {
                Variant::Plain(Policy::Dexnet) => dexnet(&bandwidths, &full, sharing)?,
                Variant::Plain(_) => independent.clone(),
                Variant::PriorsOnly => dexnet(&bandwidths, &full, PRIORS_ONLY)?,
                Variant::SharedUpdates => dexnet(&bandwidths, &full, Sharing::PAPER)?,
                Variant::WithinKernel => {
                    let base = dexnet(&bandwidths, &full, PRIORS_ONLY)?;
                    let k = p.obj.grasps.len();
                    let (a, b): (Vec<f64>, Vec<f64>) =
                        (0..k).map(|l| base.prior(l).unwrap_or((1.0, 1.0))).unzip();
                    let w = within.as_ref().map_or(bandwidths, |w| w.bandwidths);
                    let kk = crate::planner::kernel::candidate_kernel(features, &w)?;
                    Arc::new(ArmModel::new(kk, a, b)?)
                }
                Variant::PriorSet(n) => {
                    let set = &set_of[&n];
                    let pri = priors_where(&|k| set.contains(k))?;
                    let pri: Vec<_> = pri.into_iter().map(|x| x.2).collect();
                    dexnet(&bandwidths, &PriorDistances::new(features, &pri)?, sharing)?
                }
                Variant::BandwidthScale(bits) => {
                    let x = f64::from_bits(bits);
                    let bw = Bandwidths {
                        grasp: bandwidths.grasp * x,
                        gradient: bandwidths.gradient * x,
                        shape: bandwidths.shape * x,
                    };
                    dexnet(&bw, &full, sharing)?
                }
            };
            models.push(m);
        }
        // Every (trial, policy) run in parallel; each returns its normalised curve.
        let mut tasks = Vec::with_capacity(opts.trials * np);
        for trial in 0..opts.trials {
            for (slot, &v) in policies.iter().enumerate() {
                tasks.push(Task {
                    trial,
                    slot,
                    stream: format!("experiment/{}/{trial}", v.name()),
                    policy: if v.uses_dexnet() {
                        Policy::Dexnet
                    } else if v == Variant::Plain(Policy::Uniform) {
                        Policy::Uniform
                    } else {
                        Policy::Thompson
                    },
                    model: models[slot].clone(),
                });
            }
        }
        let out = run_tasks(view, &p, &tasks, opts.seed, t_max, opts.pick_at);
        let mut per_policy = vec![vec![0.0f64; t_max]; np];
        let mut picks = vec![(0usize, 0.0f64); np];
        for (task, (c, pick)) in tasks.iter().zip(&out) {
            let pi = task.slot;
            for (t, &v) in c.iter().enumerate() {
                sum[pi][t] += v;
                sum_sq[pi][t] += v * v;
                per_policy[pi][t] += v / opts.trials as f64;
            }
            if task.trial == 0 {
                picks[pi] = (*pick, p.pf[*pick]);
            }
        }
        runs += opts.trials;
        let gain = match (ti, di) {
            (Some(ti), Some(di)) => {
                Some(mean_on_grid(|t| per_policy[di][t] - per_policy[ti][t], &grid))
            }
            _ => None,
        };
        objects.push(ObjectResult {
            key: key.clone(),
            category: p.obj.category.clone(),
            candidates: p.obj.grasps.len(),
            best_pf: p.best_pf,
            neighbors,
            curves: per_policy,
            picks,
            gain,
        });
    }
    progress.finish();
    let (mean, stderr): (Vec<Vec<f64>>, Vec<Vec<f64>>) =
        sum.iter().zip(&sum_sq).map(|(s, q)| mean_and_stderr(s, q, runs)).unzip();
    Ok(ExperimentResult {
        split,
        bandwidths,
        fitted,
        within,
        sharing,
        tuning,
        uncertainty: opts.uncertainty,
        policies,
        prior_sets,
        iterations: t_max,
        trials: opts.trials,
        neighbors: opts.neighbors,
        pick_at: opts.pick_at.clamp(1, t_max.max(1)),
        mean,
        stderr,
        objects,
        skipped,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// The first iteration (1-based) at which `curve` reaches `target`, if it does.
pub fn iterations_to_reach(curve: &[f64], target: f64) -> Option<usize> {
    curve.iter().position(|&v| v >= target - 1e-12).map(|i| i + 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_is_stable_and_partitions() {
        let keys: Vec<String> = (0..50).map(|i| format!("psb/{i}")).collect();
        let s = split(&keys, 5, 10);
        assert_eq!((s.test.len(), s.validation.len(), s.prior.len()), (5, 10, 35));
        let mut all: Vec<String> =
            s.test.iter().chain(&s.validation).chain(&s.prior).cloned().collect();
        all.sort();
        let mut want = keys.clone();
        want.sort();
        assert_eq!(all, want);
        // Order of the input does not matter; adding keys keeps most assignments.
        let mut rev = keys.clone();
        rev.reverse();
        assert_eq!(split(&rev, 5, 10), s);
        let mut more = keys.clone();
        more.push("psb/new".into());
        let s2 = split(&more, 5, 10);
        let kept = s.test.iter().filter(|k| s2.test.contains(k)).count();
        assert!(kept >= 4, "{kept}");
    }

    #[test]
    fn prior_sets_are_nested_and_stable() {
        let keys: Vec<String> = (0..200).map(|i| format!("corpus/{i}")).collect();
        let sets = nested_prior_sets(&keys, &[10, 50, 500]);
        assert_eq!(sets.iter().map(|s| s.1).collect::<Vec<_>>(), [10, 50, 200]);
        assert!(sets[0].0.is_subset(&sets[1].0) && sets[1].0.is_subset(&sets[2].0));
        let mut rev = keys.clone();
        rev.reverse();
        assert_eq!(nested_prior_sets(&rev, &[10])[0].0, sets[0].0);
        // Not simply the first keys in order.
        assert_ne!(sets[0].0, keys[..10].iter().cloned().collect::<std::collections::HashSet<_>>());
    }

    #[test]
    fn the_log_grid_spans_the_run() {
        let g = log_grid(2000);
        assert_eq!((g[0], *g.last().unwrap()), (1, 2000));
        assert!(g.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(log_grid(1), [1]);
        assert_eq!(log_grid(3), [1, 2, 3]);
    }

    #[test]
    fn uncertainty_presets_are_the_papers() {
        let low = uncertainty_preset("LOW").unwrap().unwrap();
        assert_eq!(
            (low.sigma_translation, low.sigma_rotation, low.sigma_friction),
            (0.0025, 0.05, 0.05)
        );
        let high = uncertainty_preset("high").unwrap().unwrap();
        assert_eq!(
            (high.sigma_translation, high.sigma_rotation, high.sigma_friction),
            (0.01, 0.2, 0.2)
        );
        assert_eq!(uncertainty_preset("default"), Some(None));
        assert_eq!(uncertainty_preset("medium"), None);
    }

    #[test]
    fn reaching_a_target() {
        assert_eq!(iterations_to_reach(&[0.1, 0.5, 0.9, 0.8], 0.9), Some(3));
        assert_eq!(iterations_to_reach(&[0.1], 0.9), None);
    }
}

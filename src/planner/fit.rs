//! Fitting the kernel bandwidths `C_g, C_d, C_s` (DESIGN 2.7) by maximum likelihood on a
//! validation split: each validation object's grasps, with their stored `(Z, N)` labels, are
//! predicted from its nearest prior objects exactly as a plan's priors are (paper eq. VI.5), and
//! the bandwidths that make the stored labels most probable win.
//!
//! # Likelihood
//!
//! For validation grasp `j` the prior model's predictive is `theta_j ~ Beta(alpha_{j,0},
//! beta_{j,0})` with `alpha_{j,0} = 1 + sum_p k(j, p) PF_p`, `beta_{j,0} = 1 + sum_p k(j, p)
//! (1 - PF_p)`. The score is the **beta-binomial** log-likelihood of the stored counts,
//!
//! ```text
//! L(C) = sum_j [ ln C(N_j, Z_j) + ln B(Z_j + alpha_{j,0}, N_j - Z_j + beta_{j,0}) - ln B(alpha_{j,0}, beta_{j,0}) ]
//! ```
//!
//! chosen over the Beta density of the clamped point estimate `Z / N` because it is the exact
//! probability of what was stored under the model (`theta_j` from the prior, `Z_j ~
//! Binomial(N_j, theta_j)`); it needs no clamp at `P_F = 0` or 1, where the Beta density is 0 or
//! infinite and the fit would depend on the clamp (common: many grasps never or always close);
//! it weights each grasp by the evidence `N_j` it carries; and for large `N` (500 by default) it
//! tends to the Beta density of the true `P_F` up to a constant, which is what DESIGN 2.7 asks.
//!
//! # Optimiser
//!
//! Deterministic, over `ln C`: a coarse grid ([`FitOptions::grid_points`] log-spaced values per
//! bandwidth over [`FitOptions::ranges`], by default `[m / 32, 4 m]` for `m` the median
//! distance of that map over all validation-prior pairs), then coordinate refinement from the
//! best grid point: try `+- step` along each coordinate in turn, move on the first improvement,
//! halve the step after a round without one, stop below [`FitOptions::tolerance`]. A map whose
//! distances are all zero (say, no embeddings) cannot be fitted and keeps its default.
//!
//! # Cost
//!
//! The squared distances of every validation-prior grasp pair are computed once
//! ([`FitData::new`], 16 bytes per pair: 10 MB for 250 x 2500) and reused for every evaluation;
//! the shape term factors out of each prior object's sum, so the grid needs one pass of `exp`s
//! per `(C_g, C_d)` pair and a cheap one per `C_s`.

use super::PlanError;
use super::beta::ln_beta;
use super::kernel::{
    Bandwidths, GraspDistance, ObjectFeatures, PriorObject, check_candidates, check_priors,
    shape_distance_sq,
};

/// One validation object: its grasps' features and stored labels, and its nearest stored
/// objects (those a plan for it would take priors from).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct ValidationObject {
    pub features: ObjectFeatures,
    /// `(Z, N)` per grasp of `features`.
    pub counts: Vec<(u32, u32)>,
    pub priors: Vec<PriorObject>,
}

/// How [`fit_bandwidths`] searches.
#[derive(Clone, Debug, PartialEq)]
pub struct FitOptions {
    /// Log-spaced grid values per bandwidth (at least 2).
    pub grid_points: usize,
    /// `[(lo, hi); 3]` for `[C_g, C_d, C_s]`; `None`: `[m / 32, 4 m]` from the data.
    pub ranges: Option<[(f64, f64); 3]>,
    /// Refinement stops when every step of `ln C` is below this (0.01: 1%).
    pub tolerance: f64,
    /// Refinement stops after this many likelihood evaluations.
    pub max_evaluations: usize,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions { grid_points: 7, ranges: None, tolerance: 0.01, max_evaluations: 400 }
    }
}

/// The fitted bandwidths.
#[derive(Clone, Debug, PartialEq)]
pub struct Fit {
    pub bandwidths: Bandwidths,
    /// `L` at [`Self::bandwidths`].
    pub log_likelihood: f64,
    /// Every grid point and its `L`, grasp-major then gradient then shape.
    pub grid: Vec<(Bandwidths, f64)>,
    /// Likelihood evaluations after the grid.
    pub evaluations: usize,
    /// Which of `[C_g, C_d, C_s]` the data could not inform (kept at their defaults).
    pub fixed: [bool; 3],
}

/// Where a fitted bandwidth ended against the range searched.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Bound {
    Lower,
    Upper,
}

impl Fit {
    /// For each of `[C_g, C_d, C_s]` that the data informed, whether the fit ended within 1% of
    /// the lowest or highest value searched: the likelihood still rose past the edge, so the
    /// value is a limit of the search rather than a fitted optimum.
    pub fn at_bounds(&self) -> [Option<Bound>; 3] {
        let get = |b: &Bandwidths, i: usize| [b.grasp, b.gradient, b.shape][i];
        let mut out = [None; 3];
        for (i, o) in out.iter_mut().enumerate() {
            if self.fixed[i] || self.grid.is_empty() {
                continue;
            }
            let lo = self.grid.iter().map(|(b, _)| get(b, i)).fold(f64::INFINITY, f64::min);
            let hi = self.grid.iter().map(|(b, _)| get(b, i)).fold(f64::NEG_INFINITY, f64::max);
            let v = get(&self.bandwidths, i);
            if hi > lo && v <= lo * 1.01 {
                *o = Some(Bound::Lower);
            } else if hi > lo && v >= hi / 1.01 {
                *o = Some(Bound::Upper);
            }
        }
        out
    }
}

struct Block {
    /// Columns `start..start + len` of the object's distance rows.
    start: usize,
    len: usize,
    shape_sq: f64,
}

struct Object {
    counts: Vec<(u32, u32)>,
    blocks: Vec<Block>,
    pf: Vec<f64>,
    /// Row-major `grasps x pf.len()`.
    dist: Vec<GraspDistance>,
}

/// The validation data with every distance precomputed, ready for repeated evaluation.
pub struct FitData {
    objects: Vec<Object>,
    /// `sum_j ln C(N_j, Z_j)`.
    ln_binomials: f64,
    /// Median distance of each map over the validation-prior pairs (0: uninformative).
    scales: [f64; 3],
}

fn ln_choose(n: u32, z: u32) -> f64 {
    -((n as f64) + 1.0).ln() - ln_beta(z as f64 + 1.0, (n - z) as f64 + 1.0)
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mid = v.len() / 2;
    *v.select_nth_unstable_by(mid, f64::total_cmp).1
}

impl FitData {
    /// Validates the objects and computes every validation-prior distance.
    pub fn new(objects: &[ValidationObject]) -> Result<Self, PlanError> {
        let mut out = Vec::with_capacity(objects.len());
        let mut ln_binomials = 0.0;
        let mut samples: [Vec<f64>; 3] = Default::default();
        let mut grasps = 0;
        for v in objects {
            if v.features.grasps.is_empty() {
                continue;
            }
            let shape = check_candidates(&v.features)?;
            let p_total = check_priors(&v.priors, shape)?;
            if v.counts.len() != v.features.grasps.len() {
                return Err(PlanError::LengthMismatch {
                    what: "counts of validation object",
                    index: out.len(),
                    expected: v.features.grasps.len(),
                    found: v.counts.len(),
                });
            }
            for (index, &(z, n)) in v.counts.iter().enumerate() {
                if n == 0 || z > n {
                    return Err(PlanError::BadCounts { index, z, n });
                }
                ln_binomials += ln_choose(n, z);
            }
            grasps += v.counts.len();
            let mut blocks = Vec::with_capacity(v.priors.len());
            let mut start = 0;
            for o in &v.priors {
                let shape_sq = shape_distance_sq(&v.features.embedding, &o.features.embedding);
                samples[2].push(shape_sq.sqrt());
                blocks.push(Block { start, len: o.pf.len(), shape_sq });
                start += o.pf.len();
            }
            // One row per candidate, computed in parallel and kept in order.
            let dist: Vec<GraspDistance> = {
                use rayon::prelude::*;
                let rows: Vec<Vec<GraspDistance>> = v
                    .features
                    .grasps
                    .par_iter()
                    .map(|g| {
                        let mut row = Vec::with_capacity(p_total);
                        for o in &v.priors {
                            for h in &o.features.grasps {
                                row.push(GraspDistance::between(g, h));
                            }
                        }
                        row
                    })
                    .collect();
                rows.concat()
            };
            // A deterministic subsample (at most about 20000 pairs per object) for the scales.
            let stride = (dist.len() / 20_000).max(1);
            for d in dist.iter().step_by(stride) {
                samples[0].push((d.params[0].min(d.params[1]) as f64).sqrt());
                samples[1].push((d.gradients[0].min(d.gradients[1]) as f64).sqrt());
            }
            let pf = v.priors.iter().flat_map(|o| o.pf.iter().copied()).collect();
            out.push(Object { counts: v.counts.clone(), blocks, pf, dist });
        }
        if grasps == 0 {
            return Err(PlanError::NoValidationData);
        }
        let scales = samples.map(|mut s| {
            let m = median(&mut s);
            if m > 0.0 {
                m
            } else {
                let pos: Vec<f64> = s.iter().copied().filter(|&x| x > 0.0).collect();
                if pos.is_empty() { 0.0 } else { pos.iter().sum::<f64>() / pos.len() as f64 }
            }
        });
        Ok(FitData { objects: out, ln_binomials, scales })
    }

    /// Median distance of each map `[grasp, gradient, shape]` over the validation-prior pairs.
    pub fn scales(&self) -> [f64; 3] {
        self.scales
    }

    /// Per (object, grasp, prior object): `[sum_p e^{-E} PF_p, sum_p e^{-E} (1 - PF_p)]`
    /// without the shape factor.
    /// Objects are summed in parallel, each in its own fixed order, and concatenated in
    /// object order: the same bits on any number of threads.
    fn grasp_sums(&self, wg: f64, wd: f64) -> Vec<[f64; 2]> {
        use rayon::prelude::*;
        let per_object: Vec<Vec<[f64; 2]>> = self
            .objects
            .par_iter()
            .map(|o| {
                let mut out = Vec::with_capacity(o.counts.len() * o.blocks.len());
                let p = o.pf.len();
                for row in o.dist.chunks_exact(p.max(1)).take(o.counts.len()) {
                    for b in &o.blocks {
                        let (mut s1, mut s0) = (0.0, 0.0);
                        for (d, &pf) in row[b.start..b.start + b.len].iter().zip(&o.pf[b.start..]) {
                            let k = (-d.exponent(wg, wd)).exp();
                            s1 += k * pf;
                            s0 += k * (1.0 - pf);
                        }
                        out.push([s1, s0]);
                    }
                }
                out
            })
            .collect();
        per_object.concat()
    }

    fn ll_from_sums(&self, sums: &[[f64; 2]], ws: f64) -> f64 {
        let mut ll = self.ln_binomials;
        let mut it = sums.iter();
        for o in &self.objects {
            let factors: Vec<f64> = o
                .blocks
                .iter()
                .map(|b| if ws == 0.0 { 1.0 } else { (-ws * b.shape_sq).exp() })
                .collect();
            for &(z, n) in &o.counts {
                let (mut a, mut b) = (1.0, 1.0);
                for f in &factors {
                    let s = it.next().copied().unwrap_or([0.0, 0.0]);
                    a += f * s[0];
                    b += f * s[1];
                }
                let (z, n) = (z as f64, n as f64);
                ll += ln_beta(z + a, n - z + b) - ln_beta(a, b);
            }
        }
        ll
    }

    /// `L(C)` of the module comment (NaN for invalid bandwidths).
    pub fn log_likelihood(&self, bw: &Bandwidths) -> f64 {
        if bw.validate().is_err() {
            return f64::NAN;
        }
        let [wg, wd, ws] = bw.weights();
        self.ll_from_sums(&self.grasp_sums(wg, wd), ws)
    }

    /// The search of the module comment.
    pub fn fit(&self, opts: &FitOptions) -> Result<Fit, PlanError> {
        let defaults = Bandwidths::default();
        let default_c = [defaults.grasp, defaults.gradient, defaults.shape];
        let fixed = self.scales.map(|s| s == 0.0);
        let ranges = match opts.ranges {
            Some(r) => r,
            None => std::array::from_fn(|i| {
                let m = if fixed[i] { default_c[i] } else { self.scales[i] };
                (m / 32.0, 4.0 * m)
            }),
        };
        for (i, &(lo, hi)) in ranges.iter().enumerate() {
            let name = ["C_g", "C_d", "C_s"][i];
            for value in [lo, hi] {
                if !(value > 0.0 && value.is_finite()) {
                    return Err(PlanError::BadBandwidth { name, value });
                }
            }
        }
        let g = opts.grid_points.max(2);
        let axis = |i: usize| -> Vec<f64> {
            if fixed[i] {
                return vec![default_c[i].ln()];
            }
            let (lo, hi) = (ranges[i].0.ln(), ranges[i].1.ln());
            (0..g).map(|t| lo + (hi - lo) * t as f64 / (g - 1) as f64).collect()
        };
        let axes = [axis(0), axis(1), axis(2)];
        let to_bw =
            |x: [f64; 3]| Bandwidths { grasp: x[0].exp(), gradient: x[1].exp(), shape: x[2].exp() };

        // Coarse grid: one pass of exponentials per (C_g, C_d).
        let mut grid = Vec::new();
        let mut best = ([0.0; 3], f64::NEG_INFINITY);
        for &lg in &axes[0] {
            for &ld in &axes[1] {
                let bw = to_bw([lg, ld, 0.0]);
                let [wg, wd, _] = bw.weights();
                let sums = self.grasp_sums(wg, wd);
                for &ls in &axes[2] {
                    let bw = to_bw([lg, ld, ls]);
                    let ll = self.ll_from_sums(&sums, bw.weights()[2]);
                    grid.push((bw, ll));
                    if ll > best.1 {
                        best = ([lg, ld, ls], ll);
                    }
                }
            }
        }

        // Coordinate refinement, reusing the sums while only C_s moves.
        let spacing: [f64; 3] =
            std::array::from_fn(|i| if axes[i].len() > 1 { axes[i][1] - axes[i][0] } else { 0.0 });
        let mut step = spacing;
        let (mut x, mut ll_x) = best;
        let mut cache: Option<([u64; 2], Vec<[f64; 2]>)> = None;
        let mut evaluations = 0;
        let mut eval = |y: [f64; 3], evaluations: &mut usize| -> f64 {
            *evaluations += 1;
            let bw = to_bw(y);
            let [wg, wd, ws] = bw.weights();
            let key = [wg.to_bits(), wd.to_bits()];
            if cache.as_ref().map(|c| c.0) != Some(key) {
                cache = Some((key, self.grasp_sums(wg, wd)));
            }
            let sums = &cache.as_ref().map(|c| &c.1).expect("cache just filled")[..];
            self.ll_from_sums(sums, ws)
        };
        while evaluations < opts.max_evaluations {
            if (0..3).all(|i| fixed[i] || step[i] < opts.tolerance) {
                break;
            }
            let mut improved = false;
            'coords: for i in 0..3 {
                if fixed[i] || step[i] < opts.tolerance {
                    continue;
                }
                for dir in [1.0, -1.0] {
                    let mut y = x;
                    y[i] += dir * step[i];
                    let ll_y = eval(y, &mut evaluations);
                    if ll_y > ll_x {
                        x = y;
                        ll_x = ll_y;
                        improved = true;
                        continue 'coords;
                    }
                }
            }
            if !improved {
                step = step.map(|s| s * 0.5);
            }
        }
        Ok(Fit { bandwidths: to_bw(x), log_likelihood: ll_x, grid, evaluations, fixed })
    }
}

/// Fits `[C_g, C_d, C_s]` on `objects` (module comment).
pub fn fit_bandwidths(objects: &[ValidationObject], opts: &FitOptions) -> Result<Fit, PlanError> {
    FitData::new(objects)?.fit(opts)
}

#[cfg(test)]
mod tests {

    #[test]
    fn a_fit_at_the_edge_of_its_grid_is_reported() {
        let b = |grasp, gradient, shape| Bandwidths { grasp, gradient, shape };
        let grid: Vec<(Bandwidths, f64)> = [0.01, 0.1, 1.0]
            .iter()
            .flat_map(|&g| [0.5, 5.0].map(move |d| (b(g, d, 2.0), 0.0)))
            .collect();
        let fit = |at: Bandwidths, fixed| Fit {
            bandwidths: at,
            log_likelihood: 0.0,
            grid: grid.clone(),
            evaluations: 0,
            fixed,
        };
        // C_g at the top, C_d inside, C_s fixed (the data could not inform it).
        let f = fit(b(1.0, 1.0, 2.0), [false, false, true]);
        assert_eq!(f.at_bounds(), [Some(Bound::Upper), None, None]);
        let f = fit(b(0.01, 0.5, 2.0), [false, false, false]);
        assert_eq!(f.at_bounds(), [Some(Bound::Lower), Some(Bound::Lower), None]);
    }

    use super::*;
    use crate::planner::kernel::{GraspFeatures, kernel};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Beta, Binomial, Distribution, StandardNormal};

    fn normal(rng: &mut ChaCha8Rng) -> f64 {
        StandardNormal.sample(rng)
    }

    fn perturb(rng: &mut ChaCha8Rng, x: &[f32], scale: f64) -> Vec<f32> {
        // Isotropic noise of total length `scale`.
        let n: Vec<f64> = x.iter().map(|_| normal(rng)).collect();
        let norm = n.iter().map(|v| v * v).sum::<f64>().sqrt();
        x.iter().zip(&n).map(|(a, v)| a + (scale * v / norm) as f32).collect()
    }

    /// Validation objects whose labels are drawn from the prior model at `truth`: prior grasps
    /// are perturbed copies of the candidates at distances spread around each bandwidth, prior
    /// P_F follows a latent per-candidate quality, and each candidate's `theta ~ Beta(alpha_0,
    /// beta_0)` under `truth`, `Z ~ Binomial(100, theta)`.
    fn synthetic(seed: u64, truth: &Bandwidths, objects: usize) -> Vec<ValidationObject> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let c = [truth.grasp, truth.gradient, truth.shape];
        let spread = |rng: &mut ChaCha8Rng| ((rng.random::<f64>() * 2.0 - 1.0) * 1.6).exp();
        (0..objects)
            .map(|_| {
                let embedding: Vec<f32> = (0..4).map(|_| normal(&mut rng) as f32).collect();
                let grasps: Vec<GraspFeatures> = (0..30)
                    .map(|_| GraspFeatures {
                        params: std::array::from_fn(|_| (0.05 * normal(&mut rng)) as f32),
                        gradients: (0..6).map(|_| normal(&mut rng) as f32).collect(),
                    })
                    .collect();
                let quality: Vec<f64> = grasps.iter().map(|_| rng.random::<f64>()).collect();
                let features = ObjectFeatures { embedding, grasps };
                let priors: Vec<PriorObject> = (0..3)
                    .map(|_| {
                        let s = spread(&mut rng) * c[2];
                        let embedding = perturb(&mut rng, &features.embedding, s);
                        let mut grasps = Vec::new();
                        let mut pf = Vec::new();
                        for _ in 0..30 {
                            let j = rng.random_range(0..features.grasps.len());
                            let src = &features.grasps[j];
                            let (sg, sd) = (spread(&mut rng) * c[0], spread(&mut rng) * c[1]);
                            let params = perturb(&mut rng, &src.params, sg);
                            let gradients = perturb(&mut rng, &src.gradients, sd);
                            let g = GraspFeatures { params: params.try_into().unwrap(), gradients };
                            grasps.push(if rng.random::<bool>() { g.reversed() } else { g });
                            pf.push((quality[j] + 0.1 * normal(&mut rng)).clamp(0.0, 1.0));
                        }
                        PriorObject { features: ObjectFeatures { embedding, grasps }, pf }
                    })
                    .collect();
                let counts = features
                    .grasps
                    .iter()
                    .map(|g| {
                        let (mut a, mut b) = (1.0, 1.0);
                        for o in &priors {
                            for (h, &p) in o.features.grasps.iter().zip(&o.pf) {
                                let k =
                                    kernel(g, &features.embedding, h, &o.features.embedding, truth);
                                a += k * p;
                                b += k * (1.0 - p);
                            }
                        }
                        let theta = Beta::new(a, b).unwrap().sample(&mut rng);
                        let z = Binomial::new(100, theta).unwrap().sample(&mut rng) as u32;
                        (z, 100)
                    })
                    .collect();
                ValidationObject { features, counts, priors }
            })
            .collect()
    }

    #[test]
    fn beta_binomial_is_a_distribution() {
        // sum_z exp(L) over z = 0..=N is 1 for one grasp with a fixed prior.
        let g = GraspFeatures { params: [0.0; 8], gradients: vec![0.0, 0.0] };
        let h = GraspFeatures { params: [0.01; 8], gradients: vec![0.5, -0.5] };
        let prior = PriorObject {
            features: ObjectFeatures { embedding: vec![0.0], grasps: vec![h.clone(), h] },
            pf: vec![0.9, 0.6],
        };
        let total: f64 = (0..=12)
            .map(|z| {
                let v = ValidationObject {
                    features: ObjectFeatures { embedding: vec![0.0], grasps: vec![g.clone()] },
                    counts: vec![(z, 12)],
                    priors: vec![prior.clone()],
                };
                FitData::new(&[v]).unwrap().log_likelihood(&Bandwidths::default()).exp()
            })
            .sum();
        assert!((total - 1.0).abs() < 1e-12, "{total}");
    }

    #[test]
    fn recovers_a_known_bandwidth() {
        let truth = Bandwidths { grasp: 0.03, gradient: 1.5, shape: 0.8 };
        // 48 objects x 30 grasps x 3 priors x 30 grasps: over seeds 20-27 every fitted bandwidth
        // fell within a factor 1.65 of the truth (16 objects: within 2.5).
        let data = FitData::new(&synthetic(11, &truth, 48)).unwrap();
        let fit = data.fit(&FitOptions::default()).unwrap();
        let b = fit.bandwidths;
        for (got, want, name) in [
            (b.grasp, truth.grasp, "C_g"),
            (b.gradient, truth.gradient, "C_d"),
            (b.shape, truth.shape, "C_s"),
        ] {
            assert!(
                got / want < 2.0 && want / got < 2.0,
                "{name}: fitted {got}, true {want} ({b:?})"
            );
        }
        // It beats every grid point, and its own neighbours 10% away along each axis.
        assert_eq!(fit.grid.len(), 7 * 7 * 7);
        for (bw, ll) in &fit.grid {
            assert!(
                fit.log_likelihood >= *ll,
                "grid point {bw:?} has {ll} > {}",
                fit.log_likelihood
            );
        }
        assert_eq!(data.log_likelihood(&b), fit.log_likelihood);
        for f in [1.1, 1.0 / 1.1] {
            for n in [
                Bandwidths { grasp: b.grasp * f, ..b },
                Bandwidths { gradient: b.gradient * f, ..b },
                Bandwidths { shape: b.shape * f, ..b },
            ] {
                assert!(data.log_likelihood(&n) < fit.log_likelihood, "{n:?}");
            }
        }
        // And the truth scores far above bandwidths 4x off.
        let at_truth = data.log_likelihood(&truth);
        for f in [4.0, 0.25] {
            let off = Bandwidths {
                grasp: truth.grasp * f,
                gradient: truth.gradient * f,
                shape: truth.shape * f,
            };
            assert!(data.log_likelihood(&off) < at_truth - 5.0);
        }
        // Deterministic.
        assert_eq!(data.fit(&FitOptions::default()).unwrap(), fit);
    }

    #[test]
    fn uninformative_map_is_fixed() {
        let truth = Bandwidths { grasp: 0.03, gradient: 1.5, shape: 0.8 };
        let mut objs = synthetic(12, &truth, 3);
        for v in &mut objs {
            v.features.embedding.clear();
            for o in &mut v.priors {
                o.features.embedding.clear();
            }
        }
        let fit =
            fit_bandwidths(&objs, &FitOptions { grid_points: 3, ..Default::default() }).unwrap();
        assert_eq!(fit.fixed, [false, false, true]);
        assert_eq!(fit.bandwidths.shape, Bandwidths::default().shape);
    }

    #[test]
    fn bad_inputs_are_clean_errors() {
        assert_eq!(fit_bandwidths(&[], &FitOptions::default()), Err(PlanError::NoValidationData));
        let truth = Bandwidths::default();
        let mut objs = synthetic(13, &truth, 1);
        objs[0].counts[3] = (5, 4);
        assert_eq!(
            fit_bandwidths(&objs, &FitOptions::default()),
            Err(PlanError::BadCounts { index: 3, z: 5, n: 4 })
        );
        objs[0].counts.pop();
        assert!(matches!(FitData::new(&objs), Err(PlanError::LengthMismatch { .. })));
        let objs = synthetic(13, &truth, 1);
        let opts =
            FitOptions { ranges: Some([(0.0, 1.0), (1.0, 2.0), (1.0, 2.0)]), ..Default::default() };
        assert!(matches!(
            fit_bandwidths(&objs, &opts),
            Err(PlanError::BadBandwidth { name: "C_g", .. })
        ));
    }
}

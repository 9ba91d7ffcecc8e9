//! The bandit step function (paper eqs. VI.2 - VI.5, DESIGN 2.7): [`Planner`] pulls one arm per
//! [`Planner::step`], updates the Beta posteriors, and reports the arm with the highest 75% lower
//! confidence bound. The Beta special functions it calls are in [`super::beta`].
//!
//! # Sampling
//!
//! Thompson draws use [`sample_beta`](super::beta::sample_beta): `X / (X + Y)` for `X ~ Gamma(alpha)`, `Y ~ Gamma(beta)`,
//! each by Marsaglia and Tsang (2000) with `rand_distr::StandardNormal` (ziggurat) and one
//! uniform. It is exact (rejection), needs no per-distribution set-up (the parameters change
//! every step for every arm under [`Policy::Dexnet`]), and is about three times as fast as
//! constructing and sampling `rand_distr::Beta` (Cheng's BB/BC) per draw (`benches/bandit.rs`). Argmax ties go to the lowest index.
//!
//! # The reported arm
//!
//! `q_l = F^{-1}(0.25; alpha_l, beta_l)` ([`beta_quantile`](super::beta::beta_quantile): inverse of the regularised
//! incomplete beta function, continued fraction plus safeguarded Halley steps, closed forms when
//! a parameter is 1). [`Planner::best`] returns exactly the brute-force
//! `argmax_l q_l` (lowest index on ties) without computing all `K` quantiles:
//!
//! - *Independent updates* ([`Policy::Uniform`], [`Policy::Thompson`], or a kernel whose rows
//!   are sparse): a per-arm cache of `q_l`; only arms whose counts changed are recomputed, then an
//!   `O(K)` scan.
//! - *Correlated updates* ([`Policy::Dexnet`] with a dense kernel, where every arm changes every
//!   step): branch and bound with rigorous bounds. The arm with the best normal approximation
//!   `mu - 0.674 sigma` gets its exact `q*`. Every other arm must then be shown below it, by the
//!   first test that succeeds, cheapest first:
//!   1. `hi_l < q*` for `hi = max(mean, mode) - 1 / (4 S)`, `S` an upper bound on the density
//!      (Bobkov's `1 / sigma` for log-concave densities, or the density at the mode with Binet's
//!      remainder bounded): a quarter of the mass lies between `q` and the median, which lies
//!      between mean and mode for `alpha, beta > 1`. Closed forms only, vectorised over all arms;
//!      about `mu - 0.63 sigma` for large parameters.
//!   2. Dominance: `alpha_l <= alpha*`, `beta_l >= beta*` (for `l` above the best's index).
//!   3. A Gaussian envelope of the density from the curvature of `ln f` (`mu - 0.66 sigma`).
//!   4. For small parameters, the exact density maximum in place of `S` in test 1.
//!   5. One incomplete beta: `I_{q*}(alpha_l, beta_l) > 0.25 + 1e-9` means `q_l < q*`.
//!
//!   Only an arm passing none of them gets its own exact `q_l`, compared as the brute force does
//!   (an arm with bit-identical parameters shares `q*`; ties go to the lower index). In the
//!   benchmark about one arm per step gets past test 1. A test checks the result against the
//!   brute force along many runs, another each bound's soundness.

// Negated comparisons (`!(a > b)`) are deliberate: they are true for NaN too.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use std::sync::Arc;

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::arm::ArmModel;
use super::beta::{beta_quantile, inc_beta, ln_beta, sample_beta};
use super::{PlanError, Policy, RewardSource};

/// The quantile of the posterior that is reported: `q` with `P(theta >= q) = 0.75` (the paper's
/// "75% lower confidence bound").
pub const LCB_QUANTILE: f64 = 0.25;

/// Half-width of the band around [`LCB_QUANTILE`] within which a CDF comparison is not trusted
/// and the exact quantile is computed instead.
const CDF_GUARD: f64 = 1e-9;

/// Added to the bounds of the branch and bound to absorb their own rounding.
const BOUND_SLACK: f64 = 1e-12;

/// One arm's standing: its 75% lower confidence bound and posterior mean.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ranked {
    pub arm: usize,
    /// `q`: the 0.25 quantile of the arm's `Beta(alpha, beta)` posterior.
    pub lcb: f64,
    /// `alpha / (alpha + beta)`.
    pub mean: f64,
}

/// The planner for one object and one trial. See the module comment.
#[derive(Clone, Debug)]
pub struct Planner<R = ChaCha8Rng> {
    policy: Policy,
    model: Arc<ArmModel>,
    rng: R,
    alpha: Vec<f64>,
    beta: Vec<f64>,
    pulls: Vec<u32>,
    successes: Vec<u32>,
    iterations: u64,
    /// Updates go through the kernel (Dexnet with a kernel).
    correlated: bool,
    /// `best()` by branch and bound (correlated and dense) instead of the cache.
    bounded: bool,
    /// Cached exact LCBs, valid where not stale.
    lcb: Vec<f64>,
    is_stale: Vec<bool>,
    stale: Vec<usize>,
    all_stale: bool,
    best: Option<Ranked>,
    /// Branch-and-bound upper bounds and normal approximations, reused between calls.
    upper: Vec<f64>,
    approx: Vec<f64>,
}

impl<R: Rng> Planner<R> {
    /// A planner over `model.arms()` arms. [`Policy::Dexnet`] uses the model's kernel and priors;
    /// [`Policy::Uniform`] and [`Policy::Thompson`] use only its size and start from `Beta(1, 1)`.
    /// `rng` drives the Thompson draws (unused by [`Policy::Uniform`]).
    pub fn new(policy: Policy, model: Arc<ArmModel>, rng: R) -> Self {
        let k = model.arms;
        let correlated = policy == Policy::Dexnet && model.kernel.is_some();
        let (alpha, beta) = if policy == Policy::Dexnet {
            (model.alpha0.clone(), model.beta0.clone())
        } else {
            (vec![1.0; k], vec![1.0; k])
        };
        Planner {
            policy,
            bounded: correlated && model.dense,
            correlated,
            model,
            rng,
            alpha,
            beta,
            pulls: vec![0; k],
            successes: vec![0; k],
            iterations: 0,
            lcb: vec![0.0; k],
            is_stale: vec![true; k],
            stale: Vec::new(),
            all_stale: true,
            best: None,
            upper: vec![0.0; k],
            approx: vec![0.0; k],
        }
    }

    /// A planner over `arms` independent arms with `Beta(1, 1)` priors.
    pub fn independent(policy: Policy, arms: usize, rng: R) -> Result<Self, PlanError> {
        Ok(Self::new(policy, Arc::new(ArmModel::independent(arms)?), rng))
    }

    /// One iteration: choose an arm ([`Self::select`]), draw its sample from `src`, update.
    /// Returns the arm pulled.
    pub fn step(&mut self, src: &mut impl RewardSource) -> usize {
        let arm = self.select();
        let s = src.sample(arm);
        self.update(arm, s);
        arm
    }

    /// The arm the policy pulls next (draws from the planner's stream for Thompson sampling).
    pub fn select(&mut self) -> usize {
        match self.policy {
            Policy::Uniform => (self.iterations % self.alpha.len() as u64) as usize,
            Policy::Thompson | Policy::Dexnet => {
                thompson_argmax(&mut self.rng, &self.alpha, &self.beta)
            }
        }
    }

    /// Records sample `success` of `arm` (for callers that draw samples themselves).
    pub fn observe(&mut self, arm: usize, success: bool) -> Result<(), PlanError> {
        if arm >= self.alpha.len() {
            return Err(PlanError::ArmOutOfRange { arm, arms: self.alpha.len() });
        }
        self.update(arm, success);
        Ok(())
    }

    fn update(&mut self, arm: usize, s: bool) {
        self.iterations += 1;
        self.pulls[arm] += 1;
        self.successes[arm] += s as u32;
        self.best = None;
        let row = if self.correlated { self.model.kernel_row(arm) } else { None };
        match row {
            Some(row) => {
                let target = if s { &mut self.alpha } else { &mut self.beta };
                for (t, &k) in target.iter_mut().zip(row) {
                    *t += k as f64;
                }
                if self.bounded {
                    self.all_stale = true;
                } else if !self.all_stale {
                    for (l, &k) in row.iter().enumerate() {
                        if k != 0.0 && !self.is_stale[l] {
                            self.is_stale[l] = true;
                            self.stale.push(l);
                        }
                    }
                }
            }
            None => {
                if s {
                    self.alpha[arm] += 1.0;
                } else {
                    self.beta[arm] += 1.0;
                }
                if !self.all_stale && !self.is_stale[arm] {
                    self.is_stale[arm] = true;
                    self.stale.push(arm);
                }
            }
        }
    }

    /// The arm with the highest 75% lower confidence bound (lowest index on ties): exactly the
    /// brute-force argmax of [`beta_quantile`]`(0.25, alpha_l, beta_l)`, computed incrementally
    /// (see the module comment) and cached until the next update.
    pub fn best(&mut self) -> Ranked {
        if let Some(b) = self.best {
            return b;
        }
        let b = if self.bounded { self.best_bounded() } else { self.best_cached() };
        self.best = Some(b);
        b
    }

    fn ranked_arm(&self, arm: usize, lcb: f64) -> Ranked {
        let (a, b) = (self.alpha[arm], self.beta[arm]);
        Ranked { arm, lcb, mean: a / (a + b) }
    }

    fn best_cached(&mut self) -> Ranked {
        if self.all_stale {
            for l in 0..self.alpha.len() {
                self.lcb[l] = lcb_exact(self.alpha[l], self.beta[l]);
                self.is_stale[l] = false;
            }
            self.stale.clear();
            self.all_stale = false;
        } else {
            for l in self.stale.drain(..) {
                self.lcb[l] = lcb_exact(self.alpha[l], self.beta[l]);
                self.is_stale[l] = false;
            }
        }
        let mut arm = 0;
        for (l, &q) in self.lcb.iter().enumerate() {
            if q > self.lcb[arm] {
                arm = l;
            }
        }
        self.ranked_arm(arm, self.lcb[arm])
    }

    fn best_bounded(&mut self) -> Ranked {
        // Cheap upper bounds and normal approximations for every arm (a branch-free pass the
        // compiler vectorises), then the rare arms with a parameter exactly 1 (closed form).
        for (((u, m), &a), &b) in
            self.upper.iter_mut().zip(self.approx.iter_mut()).zip(&self.alpha).zip(&self.beta)
        {
            (*u, *m) = moment_bounds(a, b);
        }
        for l in 0..self.alpha.len() {
            let (a, b) = (self.alpha[l], self.beta[l]);
            if !(a > 1.0 && b > 1.0) {
                let q = lcb_exact(a, b);
                (self.upper[l], self.approx[l]) = (q, q);
            }
        }
        // The best approximation is the first contender; its exact LCB is the bar.
        let mut first = 0;
        for (l, &m) in self.approx.iter().enumerate() {
            if m > self.approx[first] {
                first = l;
            }
        }
        let mut best = first;
        let mut q_best = lcb_exact(self.alpha[first], self.beta[first]);
        for l in 0..self.alpha.len() {
            if l == first || self.upper[l] < q_best {
                continue;
            }
            let (a, b) = (self.alpha[l], self.beta[l]);
            let q = if a == self.alpha[best] && b == self.beta[best] {
                q_best
            } else {
                if l > best && a <= self.alpha[best] && b >= self.beta[best] {
                    // Dominated (q increases with alpha, decreases with beta), and a rounding
                    // tie would go to `best` anyway.
                    continue;
                }
                if envelope_certifies_below(a, b, q_best) {
                    continue;
                }
                let ln_b = ln_beta(a, b);
                // The exact density maximum improves on Binet's bound only for small parameters.
                if a.min(b) < 20.0 && lcb_upper_tight(a, b, ln_b) < q_best {
                    continue;
                }
                if cdf_with(q_best, a, b, ln_b) > LCB_QUANTILE + CDF_GUARD {
                    continue; // q_l < q_best
                }
                lcb_exact(a, b)
            };
            if q > q_best || (q == q_best && l < best) {
                best = l;
                q_best = q;
            }
        }
        self.ranked_arm(best, q_best)
    }

    /// Every arm, best first (by LCB, then lowest index): `K` exact quantiles, for reports.
    pub fn ranked(&self) -> Vec<Ranked> {
        let mut out: Vec<Ranked> = (0..self.alpha.len())
            .map(|l| self.ranked_arm(l, lcb_exact(self.alpha[l], self.beta[l])))
            .collect();
        out.sort_by(|x, y| y.lcb.total_cmp(&x.lcb).then(x.arm.cmp(&y.arm)));
        out
    }

    pub fn policy(&self) -> Policy {
        self.policy
    }

    pub fn arms(&self) -> usize {
        self.alpha.len()
    }

    /// Samples observed so far.
    pub fn iterations(&self) -> u64 {
        self.iterations
    }

    /// Times each arm was pulled.
    pub fn pulls(&self) -> &[u32] {
        &self.pulls
    }

    /// Successes observed on each arm (its own samples, not the kernel's shares).
    pub fn successes(&self) -> &[u32] {
        &self.successes
    }

    /// The current `(alpha, beta)` of `arm`.
    pub fn posterior(&self, arm: usize) -> Option<(f64, f64)> {
        Some((*self.alpha.get(arm)?, self.beta[arm]))
    }

    pub fn model(&self) -> &Arc<ArmModel> {
        &self.model
    }
}

/// One Thompson round: a draw from every posterior, the argmax (lowest index on ties).
fn thompson_argmax<R: Rng + ?Sized>(rng: &mut R, alpha: &[f64], beta: &[f64]) -> usize {
    let mut arm = 0;
    let mut top = f64::NEG_INFINITY;
    for (l, (&a, &b)) in alpha.iter().zip(beta).enumerate() {
        let t = sample_beta(rng, a, b);
        if t > top {
            top = t;
            arm = l;
        }
    }
    arm
}

/// The exact LCB `q = F^{-1}(0.25; a, b)`.
#[inline]
fn lcb_exact(a: f64, b: f64) -> f64 {
    beta_quantile(LCB_QUANTILE, a, b)
}

/// `(hi, approx)` for `a, b > 1`: an upper bound `hi >= lcb_exact(a, b)` from closed forms
/// alone, and the normal approximation `mu - 0.674 sigma`. No branches, no `ln` or `exp`:
/// `q < median - 0.25 / sup f` (a quarter of the mass lies between them), `median <=
/// max(mean, mode)` for `a, b > 1`, and `sup f <= min(1 / sigma, S)`: `1 / sigma` holds for any
/// log-concave density (Bobkov 1999; Beta with `a, b >= 1` is log-concave), and `S` is the
/// density at the mode with Binet's remainders bounded, `(N + 1) sqrt(N / (2 pi A B)) e^{1/(12
/// N)}` for `A = a - 1`, `B = b - 1`, `N = A + B` (from `Gamma(x + 1) = sqrt(2 pi x) (x / e)^x
/// e^{mu(x)}`, `0 < mu(x) < 1 / (12 x)`; `e^t <= 1 / (1 - t)`), nearly exact for large `a, b`,
/// where `hi` is about `mu - 0.627 sigma`.
#[inline]
fn moment_bounds(a: f64, b: f64) -> (f64, f64) {
    let n = a + b;
    let (n1, n2) = (n + 1.0, n - 2.0);
    let r = 1.0 / (n * n1 * n2);
    let mu = a * (n1 * n2) * r;
    let mode = (a - 1.0) * (n * n1) * r;
    let var = mu * (1.0 - mu) * (n * n2) * r;
    let sd = var.sqrt();
    // 1 / S = sqrt(2 pi A B / N) (1 - 1 / (12 N)) / (N + 1), with N = n - 2; used only where
    // 1 / (12 N) < 1/2 (else 1 / S = 0: no information).
    const TWO_PI: f64 = 2.0 * std::f64::consts::PI;
    let t = (n * n1) * r / 12.0;
    let inv_s = (TWO_PI * (a - 1.0) * (b - 1.0) * (n * n1) * r).sqrt() * (1.0 - t) * (n * n2) * r;
    let inv_s = if t < 0.5 { inv_s } else { 0.0 };
    let inv_f = sd.max(inv_s); // 1 / min(1 / sigma, S)
    let hi = (mu.max(mode) - 0.25 * inv_f).min(1.0) + BOUND_SLACK;
    (hi, mu - 0.6744897501960817 * sd)
}

/// Whether `q(a, b) < x` follows from a Gaussian envelope of the density (`a, b > 1`): `psi =
/// ln f` has `psi'' = -(A / t^2 + B / (1 - t)^2) <= -kappa` on `I = [min(x, mode), M]`, `M =
/// max(mean, mode) >= median`, so there `f(t) <= S e^{-kappa (t - mode)^2 / 2}` (`S >= sup f`
/// as in [`moment_bounds`]). If the envelope's mass over `[x, M]` is below 1/4, then `F(x) >
/// F(M) - 1/4 >= 1/4`, i.e. `q < x`. The Gaussian integral is bounded by the midpoint rule
/// where `e^{-s^2 / 2}` is concave (`|s| <= 1`), else by its maximum on the interval. About
/// `mu - 0.66 sigma` for large `a, b`; a few `sqrt`, two `cbrt`, one `exp`.
#[inline]
fn envelope_certifies_below(a: f64, b: f64, x: f64) -> bool {
    if !(a > 1.0 && b > 1.0) {
        return false;
    }
    let n = a + b;
    let (aa, bb, nn) = (a - 1.0, b - 1.0, n - 2.0);
    let mu = a / n;
    let mode = aa / nn;
    let m = mu.max(mode);
    if x > m {
        return true; // F(x) >= F(median) = 1/2
    }
    let sd = (mu * (1.0 - mu) / (n + 1.0)).sqrt();
    let t = 1.0 / (12.0 * nn);
    let s_max = if t < 0.5 {
        (nn + 1.0) * (nn / (2.0 * std::f64::consts::PI * aa * bb)).sqrt() / (1.0 - t)
    } else {
        f64::INFINITY
    };
    let f_max = s_max.min(1.0 / sd) * (1.0 + 1e-12);
    // kappa: the minimum of the convex h(t) = A / t^2 + B / (1 - t)^2 over I.
    let (lo, hi) = (x.min(mode), m.min(1.0));
    if !(lo > 0.0 && hi < 1.0) {
        return false;
    }
    let h = |t: f64| aa / (t * t) + bb / ((1.0 - t) * (1.0 - t));
    let (ca, cb) = (aa.cbrt(), bb.cbrt());
    let t_star = ca / (ca + cb);
    let kappa = if t_star <= lo {
        h(lo)
    } else if t_star >= hi {
        h(hi)
    } else {
        h(t_star)
    } * (1.0 - 1e-12);
    let rk = kappa.sqrt();
    let (u, v) = (rk * (x - mode), rk * (m - mode));
    let gauss = if u >= -1.0 && v <= 1.0 {
        let mid = 0.5 * (u + v);
        (v - u) * (-0.5 * mid * mid).exp()
    } else {
        let s2 = if u <= 0.0 && v >= 0.0 { 0.0 } else { (u * u).min(v * v) };
        (v - u) * (-0.5 * s2).exp()
    };
    f_max / rk * gauss * (1.0 + 1e-9) < 0.25
}

/// A tighter upper bound for `a, b > 1`: `max(mean, mode) - 0.25 / f(mode)` with the density's
/// exact maximum `f(mode)` (one `exp`, given `ln B(a, b)`), nearly `mu - 0.63 sigma` for large
/// `a + b`.
#[inline]
fn lcb_upper_tight(a: f64, b: f64, ln_b: f64) -> f64 {
    if !(a > 1.0 && b > 1.0) {
        return 1.0;
    }
    let n = a + b;
    let mode = (a - 1.0) / (n - 2.0);
    let f_max = ((a - 1.0) * mode.ln() + (b - 1.0) * (-mode).ln_1p() - ln_b).exp();
    let f_max = f_max * (1.0 + 1e-10); // covers its rounding
    ((a / n).max(mode) - 0.25 / f_max).min(1.0) + BOUND_SLACK
}

/// `I_x(a, b)` given `ln B(a, b)`.
#[inline]
fn cdf_with(x: f64, a: f64, b: f64, ln_b: f64) -> f64 {
    if x <= 0.0 {
        0.0
    } else if x >= 1.0 {
        1.0
    } else {
        inc_beta(x, a, b, ln_b).0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::kernel::KernelMatrix;
    use rand::{RngExt, SeedableRng};

    #[test]
    fn lcb_upper_bounds_hold() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        for i in 0..20000 {
            let (a, b) = if i % 4 == 0 {
                (1.0 + rng.random::<f64>() * 3.0, 1.0 + rng.random::<f64>() * 3.0)
            } else {
                (1.0 + (rng.random::<f64>() * 9.0).exp(), 1.0 + (rng.random::<f64>() * 9.0).exp())
            };
            let q = lcb_exact(a, b);
            let (hi, approx) = moment_bounds(a, b);
            let tight = lcb_upper_tight(a, b, ln_beta(a, b));
            assert!(q <= tight && tight <= hi + 1e-9, "Beta({a}, {b}): {q} <= {tight} <= {hi}");
            assert!(approx <= hi);
            // Bobkov's sup f <= 1 / sigma for log-concave densities, at the mode.
            let mode = (a - 1.0) / (a + b - 2.0);
            let f = ((a - 1.0) * mode.ln() + (b - 1.0) * (-mode).ln_1p() - ln_beta(a, b)).exp();
            let sd = (a * b / ((a + b).powi(2) * (a + b + 1.0))).sqrt();
            assert!(f * sd <= 1.0, "Beta({a}, {b}): sigma sup f = {}", f * sd);
        }
    }

    #[test]
    fn envelope_certificates_are_sound() {
        let mut rng = ChaCha8Rng::seed_from_u64(10);
        let mut certified = 0;
        for i in 0..40000 {
            let (a, b) = if i % 4 == 0 {
                (1.0 + rng.random::<f64>() * 5.0, 1.0 + rng.random::<f64>() * 5.0)
            } else {
                (1.0 + (rng.random::<f64>() * 9.0).exp(), 1.0 + (rng.random::<f64>() * 9.0).exp())
            };
            let q = lcb_exact(a, b);
            let sd = (a * b / ((a + b).powi(2) * (a + b + 1.0))).sqrt();
            // Points from just above q to well above it, where certification is at stake.
            let x = q + sd * (rng.random::<f64>() * 0.2).powi(2) * 10.0;
            if envelope_certifies_below(a, b, x) {
                certified += 1;
                assert!(q < x, "Beta({a}, {b}): certified q < {x} but q = {q}");
            }
            assert!(!envelope_certifies_below(a, b, q), "Beta({a}, {b}) at q itself");
        }
        assert!(certified > 10000, "only {certified} certified");
    }

    /// Bernoulli arms with their own stream.
    struct Arms {
        p: Vec<f64>,
        rng: ChaCha8Rng,
    }

    impl Arms {
        fn new(p: Vec<f64>, seed: u64) -> Self {
            Arms { p, rng: ChaCha8Rng::seed_from_u64(seed) }
        }
    }

    impl RewardSource for Arms {
        fn sample(&mut self, arm: usize) -> bool {
            self.rng.random::<f64>() < self.p[arm]
        }
    }

    fn brute_best<R: Rng>(p: &Planner<R>) -> Ranked {
        let mut best: Option<Ranked> = None;
        for l in 0..p.arms() {
            let (a, b) = p.posterior(l).unwrap();
            let q = beta_quantile(LCB_QUANTILE, a, b);
            if best.is_none_or(|r| q > r.lcb) {
                best = Some(Ranked { arm: l, lcb: q, mean: a / (a + b) });
            }
        }
        best.unwrap()
    }

    fn planner(policy: Policy, model: &Arc<ArmModel>, seed: u64) -> Planner {
        Planner::new(policy, model.clone(), ChaCha8Rng::seed_from_u64(seed))
    }

    /// An SE kernel over random 1-D positions, priors from pseudo-observations, arm
    /// probabilities smooth in the position.
    fn smooth_model(
        k: usize,
        width: f64,
        seed: u64,
        with_priors: bool,
    ) -> (Arc<ArmModel>, Vec<f64>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let x: Vec<f64> = (0..k).map(|_| rng.random()).collect();
        let mut kernel = Vec::with_capacity(k * k);
        for i in 0..k {
            for j in 0..k {
                let k = (-(x[i] - x[j]).powi(2) / (2.0 * width * width)).exp();
                kernel.push(if k < 1e-4 { 0.0 } else { k as f32 }); // narrow kernels are sparse
            }
        }
        let p: Vec<f64> = x.iter().map(|&t| 0.5 + 0.4 * (6.0 * t).sin()).collect();
        let (mut a0, mut b0) = (vec![1.0; k], vec![1.0; k]);
        if with_priors {
            for l in 0..k {
                let w = rng.random::<f64>() * 30.0;
                a0[l] += w * p[l];
                b0[l] += w * (1.0 - p[l]);
            }
        }
        let km = KernelMatrix::new(k, k, kernel).unwrap();
        (Arc::new(ArmModel::new(km, a0, b0).unwrap()), p)
    }

    #[test]
    fn best_equals_brute_force_argmax() {
        // (seed, policy, kernel width, priors, branch and bound expected)
        for (seed, policy, width, priors, bounded) in [
            (1, Policy::Dexnet, 0.05, true, true),
            (2, Policy::Dexnet, 0.2, false, true),
            (3, Policy::Dexnet, 0.01, true, false), // sparse rows: the cache
            (6, Policy::Dexnet, 2.0, true, true),   // nearly identical arms
            (7, Policy::Dexnet, 0.5, false, true),
            (4, Policy::Thompson, 0.1, false, false),
            (5, Policy::Uniform, 0.1, false, false),
        ] {
            let (model, p) = smooth_model(80, width, seed, priors);
            let mut pl = planner(policy, &model, seed);
            assert_eq!(pl.bounded, bounded, "{policy} width {width}");
            let mut src = Arms::new(p, 100 + seed);
            for t in 0..1500 {
                if t > 0 {
                    pl.step(&mut src);
                }
                let b = pl.best();
                assert_eq!(b, brute_best(&pl), "{policy} seed {seed} iteration {t}");
                assert_eq!(pl.best(), b); // cached
                if t % 100 == 0 {
                    assert_eq!(b, pl.ranked()[0]);
                }
            }
        }
    }

    #[test]
    fn best_breaks_ties_by_lowest_index() {
        // Clusters of identical arms (kernel 1 within a cluster): every member has the same
        // posterior, so the lowest index of the best cluster must win, as in the brute force.
        let k = 24;
        let cluster = |l: usize| l % 3;
        let kernel: Vec<f32> =
            (0..k * k).map(|i| (cluster(i / k) == cluster(i % k)) as u8 as f32).collect();
        let model = Arc::new(
            ArmModel::new(KernelMatrix::new(k, k, kernel).unwrap(), vec![1.0; k], vec![1.0; k])
                .unwrap(),
        );
        let p: Vec<f64> = (0..k).map(|l| [0.3, 0.5, 0.7][cluster(l)]).collect();
        let mut pl = planner(Policy::Dexnet, &model, 1);
        let mut src = Arms::new(p, 2);
        for _ in 0..300 {
            pl.step(&mut src);
            let b = pl.best();
            assert_eq!(b, brute_best(&pl));
            assert!(b.arm < 3);
        }
        // The whole best cluster ranks first, in index order.
        let c = pl.best().arm;
        let r = pl.ranked();
        let top: Vec<usize> = r.iter().take(8).map(|r| r.arm).collect();
        assert_eq!(top, (0..8).map(|i| c + 3 * i).collect::<Vec<_>>());
        assert!(r[..8].iter().all(|x| x.lcb == r[0].lcb) && r[8].lcb < r[0].lcb);
    }

    #[test]
    fn thompson_concentrates_on_the_best_arm() {
        let mut pulls = [0u32; 3];
        for seed in 0..10 {
            let mut pl =
                Planner::independent(Policy::Thompson, 3, ChaCha8Rng::seed_from_u64(seed)).unwrap();
            let mut src = Arms::new(vec![0.2, 0.5, 0.8], 50 + seed);
            for _ in 0..1000 {
                pl.step(&mut src);
            }
            assert_eq!(pl.best().arm, 2, "seed {seed}");
            assert!(pl.pulls()[2] > 850, "seed {seed}: {:?}", pl.pulls());
            for (t, n) in pulls.iter_mut().zip(pl.pulls()) {
                *t += n;
            }
            assert_eq!(pl.iterations(), 1000);
            assert_eq!(pl.pulls().iter().sum::<u32>(), 1000);
        }
        assert!(pulls[0] < pulls[1] && pulls[1] < pulls[2], "{pulls:?}");
    }

    #[test]
    fn uniform_cycles() {
        let mut pl =
            Planner::independent(Policy::Uniform, 7, ChaCha8Rng::seed_from_u64(0)).unwrap();
        let mut src = Arms::new(vec![0.5; 7], 1);
        let arms: Vec<usize> = (0..30).map(|_| pl.step(&mut src)).collect();
        let want: Vec<usize> = (0..30).map(|t| t % 7).collect();
        assert_eq!(arms, want);
        assert_eq!(pl.pulls(), [5, 5, 4, 4, 4, 4, 4]);
        for l in 0..7 {
            let (a, b) = pl.posterior(l).unwrap();
            assert_eq!(a + b, 2.0 + pl.pulls()[l] as f64);
            assert_eq!(a, 1.0 + pl.successes()[l] as f64);
        }
    }

    #[test]
    fn dexnet_with_identity_kernel_is_thompson() {
        let k = 40;
        let model =
            Arc::new(ArmModel::new(KernelMatrix::identity(k), vec![1.0; k], vec![1.0; k]).unwrap());
        let p: Vec<f64> = (0..k).map(|l| (l as f64 * 0.37).sin().abs()).collect();
        for seed in 0..4 {
            let mut d = planner(Policy::Dexnet, &model, seed);
            let mut t = planner(Policy::Thompson, &model, seed);
            let (mut sd, mut st) = (Arms::new(p.clone(), seed + 9), Arms::new(p.clone(), seed + 9));
            for _ in 0..1500 {
                assert_eq!(d.step(&mut sd), t.step(&mut st));
                assert_eq!(d.best(), t.best());
            }
            for l in 0..k {
                assert_eq!(d.posterior(l), t.posterior(l));
            }
        }
        // And the independent model with Dexnet likewise.
        let ind = Arc::new(ArmModel::independent(k).unwrap());
        let mut d = planner(Policy::Dexnet, &ind, 3);
        let mut t = planner(Policy::Thompson, &model, 3);
        let (mut sd, mut st) = (Arms::new(p.clone(), 1), Arms::new(p, 1));
        for _ in 0..500 {
            assert_eq!(d.step(&mut sd), t.step(&mut st));
            assert_eq!(d.best(), t.best());
        }
    }

    /// Iterations until `best()` reports an optimal arm and keeps doing so to the end (`t_max`
    /// if it never settles).
    fn time_to_find<R: Rng>(
        mut pl: Planner<R>,
        src: &mut Arms,
        optimal: impl Fn(usize) -> bool,
        t_max: usize,
    ) -> usize {
        let mut found = t_max;
        for t in 0..t_max {
            pl.step(src);
            if optimal(pl.best().arm) {
                found = found.min(t + 1);
            } else {
                found = t_max;
            }
        }
        found
    }

    #[test]
    fn perfect_prior_finds_the_best_arm_sooner_than_thompson() {
        // 30 arms in 3 clusters of identical grasps (kernel 1 within a cluster, 0 across).
        let k = 30;
        let cluster = |l: usize| l % 3;
        let kernel: Vec<f32> =
            (0..k * k).map(|i| (cluster(i / k) == cluster(i % k)) as u8 as f32).collect();
        let model = Arc::new(
            ArmModel::new(KernelMatrix::new(k, k, kernel).unwrap(), vec![1.0; k], vec![1.0; k])
                .unwrap(),
        );
        let p: Vec<f64> = (0..k).map(|l| [0.55, 0.75, 0.65][cluster(l)]).collect();
        let optimal = |arm: usize| cluster(arm) == 1;
        let (mut dex, mut ts) = (0, 0);
        let seeds = 20;
        for seed in 0..seeds {
            dex += time_to_find(
                planner(Policy::Dexnet, &model, seed),
                &mut Arms::new(p.clone(), 1000 + seed),
                optimal,
                600,
            );
            ts += time_to_find(
                planner(Policy::Thompson, &model, seed),
                &mut Arms::new(p.clone(), 1000 + seed),
                optimal,
                600,
            );
        }
        let (dex, ts) = (dex as f64 / seeds as f64, ts as f64 / seeds as f64);
        assert!(dex * 1.5 < ts, "mean iterations to find: dexnet {dex}, thompson {ts}");
    }

    #[test]
    fn bad_inputs_are_clean_errors() {
        assert_eq!(ArmModel::independent(0), Err(PlanError::NoCandidates));
        assert!(Planner::independent(Policy::Thompson, 0, ChaCha8Rng::seed_from_u64(0)).is_err());
        let km = |v: Vec<f32>| KernelMatrix::new(2, 2, v).unwrap();
        let ones = || vec![1.0; 2];
        assert!(matches!(
            ArmModel::new(km(vec![1.0, 0.5, 0.5, 0.9]), ones(), ones()),
            Err(PlanError::BadKernel { row: 1, col: 1, .. })
        ));
        assert!(matches!(
            ArmModel::new(km(vec![1.0, f32::NAN, 0.5, 1.0]), ones(), ones()),
            Err(PlanError::BadKernel { row: 0, col: 1, .. })
        ));
        assert!(matches!(
            ArmModel::new(km(vec![1.0, 1.5, 0.5, 1.0]), ones(), ones()),
            Err(PlanError::BadKernel { row: 0, col: 1, .. })
        ));
        assert!(matches!(
            ArmModel::new(km(vec![1.0, 0.5, 0.5, 1.0]), vec![1.0, 0.5], ones()),
            Err(PlanError::BadPrior { arm: 1, .. })
        ));
        assert!(matches!(
            ArmModel::new(km(vec![1.0, 0.5, 0.5, 1.0]), vec![1.0], ones()),
            Err(PlanError::LengthMismatch { .. })
        ));
        assert!(matches!(
            ArmModel::new(KernelMatrix::new(2, 3, vec![1.0; 6]).unwrap(), ones(), ones()),
            Err(PlanError::BadKernel { .. })
        ));
        assert_eq!(
            ArmModel::new(KernelMatrix::identity(0), vec![], vec![]),
            Err(PlanError::NoCandidates)
        );
        let mut pl = Planner::independent(Policy::Dexnet, 2, ChaCha8Rng::seed_from_u64(0)).unwrap();
        assert_eq!(pl.observe(2, true), Err(PlanError::ArmOutOfRange { arm: 2, arms: 2 }));
        pl.observe(1, true).unwrap();
        assert_eq!(pl.posterior(1), Some((2.0, 1.0)));
        assert_eq!(pl.posterior(2), None);
        assert_eq!(pl.best().arm, 1);
    }
}

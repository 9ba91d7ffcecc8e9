//! The correlated-bandit grasp planner (DESIGN 2.7; Mahler et al., ICRA 2016, section VI).
//!
//! The `K` candidate grasps of a new object are the arms of a Bernoulli bandit: pulling arm `j`
//! draws one binary quality sample `S_j` (one perturbed force-closure test,
//! `quality::robust::sample_closure`), which succeeds with the unknown probability `P_F(j)`.
//! This module is pure logic: it never touches geometry, the store or the command line. Rewards
//! come from a [`RewardSource`], so every policy can be tested with synthetic arms.
//!
//! - [`bandit`]: the [`Planner`] step function for the three [`Policy`] values and the cheap
//!   exact `best()`.
//! - [`arm`]: the [`ArmModel`] of one plan (kernel among the candidates, prior Beta parameters).
//! - [`beta`]: the Beta special functions (regularised incomplete beta and its inverse) and the
//!   Beta sampler.
//! - [`kernel`]: the feature types, the squared-exponential kernel over grasp parameters,
//!   depthmap gradients and object embeddings, and the kernel matrices and prior counts an
//!   [`ArmModel`] is built from.
//! - [`fit`]: choosing the three bandwidths by maximum likelihood on a validation split.
//!
//! # Model (paper eqs. VI.2 - VI.5)
//!
//! Each arm `l` keeps a Beta posterior `Beta(alpha_l, beta_l)` over `P_F(l)`.
//!
//! - **Priors**: `alpha_{l,0} = 1 + sum_p k(l, p) PF_p`, `beta_{l,0} = 1 + sum_p k(l, p) (1 - PF_p)`
//!   over the prior grasps `p` of the `M` nearest stored objects, `PF_p = Z_p / N_p` (one
//!   fractional pseudo-observation per prior grasp). [`Policy::Dexnet`] only; the baselines start
//!   from `Beta(1, 1)`.
//! - **Update**: after sample `S` of arm `j`, every arm `l` gets `alpha_l += k(j, l) S` and
//!   `beta_l += k(j, l) (1 - S)`, with `k(j, j) = 1` ([`Policy::Dexnet`]); the baselines update
//!   arm `j` alone.
//! - **Selection**: [`Policy::Thompson`] and [`Policy::Dexnet`] draw `theta_l ~ Beta(alpha_l,
//!   beta_l)` for every arm and pull the argmax; [`Policy::Uniform`] pulls the arms round robin.
//! - **Report**: the arm with the highest `q_l`, the 75% lower confidence bound of `P_F(l)`:
//!   the value with `P(theta_l >= q_l) = 0.75`, i.e. the 0.25 quantile of `Beta(alpha_l,
//!   beta_l)` ([`LCB_QUANTILE`]). Ties go to the lowest arm index.
//!
//! # Conventions
//!
//! Probabilities and Beta parameters are `f64`; features and kernel entries are `f32` (the
//! kernel is accumulated in `f32` lanes and rounded once). Every random draw comes from the
//! generic `R: rand::Rng` the [`Planner`] owns (normally a seeded `rand_chacha::ChaCha8Rng`), so
//! a run is a pure function of the seed and the reward source. Nothing here panics on bad input:
//! constructors validate and return [`PlanError`].

pub mod arm;
pub mod bandit;
pub mod beta;
pub mod fit;
pub mod kernel;

use std::fmt;
use std::str::FromStr;

pub use arm::{ArmModel, Sharing};
pub use bandit::{LCB_QUANTILE, Planner, Ranked};
pub use beta::{beta_cdf, beta_quantile, ln_beta, ln_gamma, sample_beta};
pub use fit::{Fit, FitOptions, ValidationObject, fit_bandwidths};
pub use kernel::{
    Bandwidths, GRASP_PARAMS, GraspDistance, GraspFeatures, KernelMatrix, ObjectFeatures,
    PriorObject,
};

/// Why a plan, model or fit could not be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PlanError {
    #[error("no candidate grasps to plan over; sample grasps for the object first")]
    NoCandidates,
    #[error("unknown policy {0:?}; use uniform, thompson or dexnet")]
    UnknownPolicy(String),
    #[error("{what} {index} has a non-finite value; recompute its features")]
    NonFinite { what: &'static str, index: usize },
    #[error(
        "{what} {index} has {found} values where {expected} were expected; every grasp and \
         object of a plan must use the same feature sizes"
    )]
    LengthMismatch { what: &'static str, index: usize, expected: usize, found: usize },
    #[error(
        "depthmap gradient vectors have odd length {0}; they must hold the two contacts' \
         halves (features::feature_vector)"
    )]
    OddGradients(usize),
    #[error(
        "bandwidth {name} is {value}; use a positive length (infinity ignores that feature map)"
    )]
    BadBandwidth { name: &'static str, value: f64 },
    #[error(
        "sharing parameter {0} is invalid; the update scale multiplies C_g and C_d for sharing \
         evidence between candidates (0 to 1) and the prior cap is a number of \
         pseudo-observations (at least 0)"
    )]
    BadUpdateScale(f64),
    #[error("P_F of prior grasp {index} is {value}; use a probability in [0, 1]")]
    BadProbability { index: usize, value: f64 },
    #[error("counts Z = {z}, N = {n} of grasp {index} are invalid; need N >= 1 and Z <= N")]
    BadCounts { index: usize, z: u32, n: u32 },
    #[error(
        "kernel entry ({row}, {col}) is {value}; entries must lie in [0, 1] with 1 on the \
         diagonal, in a K x K matrix"
    )]
    BadKernel { row: usize, col: usize, value: f64 },
    #[error(
        "prior Beta({alpha}, {beta}) of arm {arm} is invalid; both parameters must be finite and at least 1"
    )]
    BadPrior { arm: usize, alpha: f64, beta: f64 },
    #[error("arm {arm} is out of range for a plan over {arms} arms")]
    ArmOutOfRange { arm: usize, arms: usize },
    #[error(
        "no validation grasps to fit bandwidths on; give objects with grasps and prior objects"
    )]
    NoValidationData,
}

/// How the planner allocates samples (DESIGN 2.7: the paper's method and its two baselines).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Policy {
    /// Uniform allocation (UA): arms in turn, `0, 1, ..., K - 1, 0, ...`; uses no randomness.
    Uniform,
    /// Thompson sampling (TS) with independent `Beta(1, 1)` priors.
    Thompson,
    /// Dex-Net: Thompson sampling over the correlated Beta-Bernoulli model of an [`ArmModel`].
    Dexnet,
}

impl Policy {
    /// All policies, in the order the experiment reports them.
    pub const ALL: [Policy; 3] = [Policy::Uniform, Policy::Thompson, Policy::Dexnet];

    /// The name [`FromStr`] accepts: `uniform`, `thompson` or `dexnet`.
    pub fn name(self) -> &'static str {
        match self {
            Policy::Uniform => "uniform",
            Policy::Thompson => "thompson",
            Policy::Dexnet => "dexnet",
        }
    }
}

impl fmt::Display for Policy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Policy {
    type Err = PlanError;

    /// `uniform`, `thompson` or `dexnet`, ignoring ASCII case and surrounding white space.
    fn from_str(s: &str) -> Result<Self, PlanError> {
        let t = s.trim();
        Policy::ALL
            .into_iter()
            .find(|p| t.eq_ignore_ascii_case(p.name()))
            .ok_or_else(|| PlanError::UnknownPolicy(s.to_owned()))
    }
}

/// Where binary quality samples come from: `sample(j)` is one draw of `S_j ~ Bernoulli(P_F(j))`
/// for candidate `j` (in the pipeline, one `sample_closure` of grasp `j` with its own stream).
pub trait RewardSource {
    fn sample(&mut self, arm: usize) -> bool;
}

/// Any `FnMut(usize) -> bool` is a reward source.
impl<F: FnMut(usize) -> bool> RewardSource for F {
    fn sample(&mut self, arm: usize) -> bool {
        self(arm)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn policy_names_round_trip() {
        for p in Policy::ALL {
            assert_eq!(p.name().parse::<Policy>(), Ok(p));
            assert_eq!(p.to_string(), p.name());
        }
        assert_eq!(" DexNet ".parse::<Policy>(), Ok(Policy::Dexnet));
        assert_eq!("ucb".parse::<Policy>(), Err(PlanError::UnknownPolicy("ucb".into())));
        let msg = "ucb".parse::<Policy>().unwrap_err().to_string();
        assert!(msg.contains("uniform, thompson or dexnet"), "{msg}");
    }

    #[test]
    fn closures_are_reward_sources() {
        let mut calls = Vec::new();
        let mut src = |arm: usize| {
            calls.push(arm);
            arm == 1
        };
        assert!(!RewardSource::sample(&mut src, 0));
        assert!(RewardSource::sample(&mut src, 1));
        assert_eq!(calls, [0, 1]);
    }
}

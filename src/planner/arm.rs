//! [`ArmModel`]: the correlation structure of one plan, the `K x K` kernel among the candidate
//! grasps and their prior Beta parameters (paper eqs. VI.2 - VI.3). Built from features by
//! [`ArmModel::from_features`] on the kernels of [`super::kernel`], or with independent arms for
//! the baselines; validated on construction and then only read by the [`super::bandit::Planner`].

// Negated comparisons (`!(a > b)`) are deliberate: they are true for NaN too.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::PlanError;
use super::kernel::{
    Bandwidths, KernelMatrix, ObjectFeatures, PriorDistances, PriorObject, candidate_kernel,
    prior_counts, prior_kernel,
};

/// How far evidence spreads in a Dex-Net plan beyond the paper's model. The kernel fitted by
/// likelihood is right for the priors but can pool too widely for updates, and the priors of a
/// candidate among many similar prior grasps can weigh as much as hundreds of samples, so the
/// bandit is slow to leave them: both made the policy end below Thompson sampling. The
/// experiment chooses both numbers by the bandit's simulated outcome on validation objects.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sharing {
    /// Multiplies `C_g` and `C_d` of the kernel that spreads each sample to the other
    /// candidates, in `[0, 1]`: 1 shares as widely as the priors (the paper), 0 not at all.
    pub update_scale: f64,
    /// The most pseudo-observations an arm's prior may hold (`alpha_0 + beta_0 - 2`, scaled
    /// down keeping its mean); infinity: no cap (the paper).
    pub prior_cap: f64,
}

impl Sharing {
    /// The paper's model: updates through the prior kernel, priors uncapped.
    pub const PAPER: Sharing = Sharing { update_scale: 1.0, prior_cap: f64::INFINITY };

    pub fn validate(&self) -> Result<(), PlanError> {
        if !(0.0..=1.0).contains(&self.update_scale) {
            return Err(PlanError::BadUpdateScale(self.update_scale));
        }
        if !(self.prior_cap >= 0.0) {
            return Err(PlanError::BadUpdateScale(self.prior_cap));
        }
        Ok(())
    }
}

impl Default for Sharing {
    fn default() -> Self {
        Sharing::PAPER
    }
}

/// The correlation structure of one plan: the `K x K` kernel `k(j, l)` among the candidates and
/// their prior Beta parameters. Built once per object (normally by
/// [`ArmModel::from_features`]); shared by every trial through an `Arc`.
#[derive(Clone, Debug, PartialEq)]
pub struct ArmModel {
    pub(super) arms: usize,
    /// Row-major `K x K`; `None` is the identity (independent arms).
    pub(super) kernel: Option<Vec<f32>>,
    pub(super) alpha0: Vec<f64>,
    pub(super) beta0: Vec<f64>,
    /// More than a quarter of the off-diagonal entries are non-zero: a pull changes most arms.
    pub(super) dense: bool,
}

impl ArmModel {
    /// `arms` independent arms with `Beta(1, 1)` priors.
    pub fn independent(arms: usize) -> Result<Self, PlanError> {
        if arms == 0 {
            return Err(PlanError::NoCandidates);
        }
        Ok(ArmModel {
            arms,
            kernel: None,
            alpha0: vec![1.0; arms],
            beta0: vec![1.0; arms],
            dense: false,
        })
    }

    /// A model from a square kernel (entries in `[0, 1]`, exactly 1 on the diagonal; row `j` is
    /// used when arm `j` is pulled, so it need not be symmetric) and prior parameters (finite,
    /// at least 1).
    pub fn new(kernel: KernelMatrix, alpha0: Vec<f64>, beta0: Vec<f64>) -> Result<Self, PlanError> {
        let arms = kernel.rows();
        if arms == 0 {
            return Err(PlanError::NoCandidates);
        }
        if kernel.cols() != arms {
            return Err(PlanError::BadKernel { row: 0, col: kernel.cols(), value: f64::NAN });
        }
        for (what, v) in [("alpha0", &alpha0), ("beta0", &beta0)] {
            if v.len() != arms {
                return Err(PlanError::LengthMismatch {
                    what,
                    index: 0,
                    expected: arms,
                    found: v.len(),
                });
            }
        }
        for l in 0..arms {
            let (a, b) = (alpha0[l], beta0[l]);
            if !(a.is_finite() && b.is_finite() && a >= 1.0 && b >= 1.0) {
                return Err(PlanError::BadPrior { arm: l, alpha: a, beta: b });
            }
        }
        let values = kernel.into_values();
        let mut nonzero = 0usize;
        for (i, &k) in values.iter().enumerate() {
            let (row, col) = (i / arms, i % arms);
            let ok = if row == col { k == 1.0 } else { (0.0..=1.0).contains(&k) };
            if !ok {
                return Err(PlanError::BadKernel { row, col, value: k as f64 });
            }
            nonzero += (row != col && k != 0.0) as usize;
        }
        let dense = nonzero * 4 > arms * (arms - 1);
        Ok(ArmModel { arms, kernel: Some(values), alpha0, beta0, dense })
    }

    /// `K`.
    pub fn arms(&self) -> usize {
        self.arms
    }

    /// `k(j, .)`, or `None` for independent arms.
    pub fn kernel_row(&self, j: usize) -> Option<&[f32]> {
        self.kernel.as_ref().and_then(|k| k.get(j * self.arms..(j + 1) * self.arms))
    }

    /// `(alpha_{l,0}, beta_{l,0})`.
    pub fn prior(&self, l: usize) -> Option<(f64, f64)> {
        Some((*self.alpha0.get(l)?, self.beta0[l]))
    }

    /// The model of one plan (DESIGN 2.7): the candidate kernel, and priors from the grasps of
    /// the given nearest objects (no objects: `Beta(1, 1)` priors).
    pub fn from_features(
        cands: &ObjectFeatures,
        priors: &[PriorObject],
        bw: &Bandwidths,
    ) -> Result<ArmModel, PlanError> {
        let kk = candidate_kernel(cands, bw)?;
        let kp = prior_kernel(cands, priors, bw)?;
        let pf: Vec<f64> = priors.iter().flat_map(|o| o.pf.iter().copied()).collect();
        let (alpha, beta) = prior_counts(&kp, &pf)?;
        ArmModel::new(kk, alpha, beta)
    }

    /// [`ArmModel::from_features`] with the evidence shared through a narrower kernel than the
    /// priors and the priors' weight capped ([`Sharing`]). `Sharing::PAPER` is
    /// [`ArmModel::from_features`].
    pub fn from_features_scaled(
        cands: &ObjectFeatures,
        priors: &[PriorObject],
        bw: &Bandwidths,
        sharing: Sharing,
    ) -> Result<ArmModel, PlanError> {
        sharing.validate()?;
        if sharing == Sharing::PAPER {
            return ArmModel::from_features(cands, priors, bw);
        }
        ArmModel::from_distances(cands, &PriorDistances::new(cands, priors)?, bw, sharing)
    }

    /// [`ArmModel::from_features_scaled`] from precomputed candidate-prior distances (the same
    /// model, bit for bit), for building several models of one object.
    pub fn from_distances(
        cands: &ObjectFeatures,
        dist: &PriorDistances,
        bw: &Bandwidths,
        sharing: Sharing,
    ) -> Result<ArmModel, PlanError> {
        sharing.validate()?;
        let kp = dist.kernel(bw)?;
        let (mut alpha, mut beta) = prior_counts(&kp, dist.pf())?;
        for (a, b) in alpha.iter_mut().zip(beta.iter_mut()) {
            let n = (*a - 1.0) + (*b - 1.0);
            if n > sharing.prior_cap {
                let f = sharing.prior_cap / n;
                *a = 1.0 + (*a - 1.0) * f;
                *b = 1.0 + (*b - 1.0) * f;
            }
        }
        let kk = if sharing.update_scale == 0.0 {
            KernelMatrix::identity(cands.grasps.len())
        } else {
            let narrow = Bandwidths {
                grasp: bw.grasp * sharing.update_scale,
                gradient: bw.gradient * sharing.update_scale,
                shape: bw.shape,
            };
            candidate_kernel(cands, &narrow)?
        };
        ArmModel::new(kk, alpha, beta)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::kernel::GraspFeatures;

    fn grasp(x: f64, grad: f32) -> GraspFeatures {
        GraspFeatures::from_geometry(
            [x, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [[x, -0.02, 0.0], [x, 0.02, 0.0]],
            [0.0, 0.0, 0.0],
            vec![grad, -grad],
        )
    }

    fn object(xs: &[f64]) -> ObjectFeatures {
        ObjectFeatures {
            embedding: vec![0.5, 0.25],
            grasps: xs.iter().map(|&x| grasp(x, x as f32 * 10.0)).collect(),
        }
    }

    #[test]
    fn from_features_is_the_kernels_and_the_prior_counts() {
        let bw = Bandwidths { grasp: 0.05, gradient: 2.0, shape: 1.0 };
        let cands = object(&[0.0, 0.01, 0.03, 0.06]);
        let priors = vec![
            PriorObject { features: object(&[0.0, 0.05]), pf: vec![0.9, 0.1] },
            PriorObject { features: object(&[0.02]), pf: vec![0.5] },
        ];
        let model = ArmModel::from_features(&cands, &priors, &bw).unwrap();
        let kk = candidate_kernel(&cands, &bw).unwrap();
        let kp = prior_kernel(&cands, &priors, &bw).unwrap();
        let (a, b) = prior_counts(&kp, &[0.9, 0.1, 0.5]).unwrap();
        assert_eq!(model.arms(), 4);
        for l in 0..4 {
            assert_eq!(model.prior(l), Some((a[l], b[l])));
            assert_eq!(model.kernel_row(l).unwrap(), kk.row(l).unwrap());
            // 1 + sum k PF, written out.
            let want: f64 = 1.0
                + (0..3).map(|p| kp.get(l, p).unwrap() as f64 * [0.9, 0.1, 0.5][p]).sum::<f64>();
            assert!((a[l] - want).abs() < 1e-12);
        }
        assert_eq!(model.prior(4), None);
        // No prior objects: Beta(1, 1) everywhere, the kernel unchanged.
        let flat = ArmModel::from_features(&cands, &[], &bw).unwrap();
        assert!((0..4).all(|l| flat.prior(l) == Some((1.0, 1.0))));
    }

    #[test]
    fn a_narrower_update_kernel_keeps_the_priors_and_a_cap_keeps_their_mean() {
        let bw = Bandwidths { grasp: 0.05, gradient: 2.0, shape: 1.0 };
        let cands = object(&[0.0, 0.01, 0.03, 0.06]);
        let priors = vec![PriorObject { features: object(&[0.0, 0.05]), pf: vec![0.9, 0.1] }];
        let sh = |update_scale, prior_cap| Sharing { update_scale, prior_cap };
        let full = ArmModel::from_features(&cands, &priors, &bw).unwrap();
        assert_eq!(
            ArmModel::from_features_scaled(&cands, &priors, &bw, Sharing::PAPER).unwrap(),
            full
        );
        let inf = f64::INFINITY;
        let none = ArmModel::from_features_scaled(&cands, &priors, &bw, sh(0.0, inf)).unwrap();
        let half = ArmModel::from_features_scaled(&cands, &priors, &bw, sh(0.5, inf)).unwrap();
        let capped = ArmModel::from_features_scaled(&cands, &priors, &bw, sh(1.0, 0.5)).unwrap();
        let narrow = Bandwidths { grasp: 0.025, gradient: 1.0, shape: 1.0 };
        let kk = candidate_kernel(&cands, &narrow).unwrap();
        for l in 0..4 {
            // Same priors at every scale.
            assert_eq!(none.prior(l), full.prior(l));
            assert_eq!(half.prior(l), full.prior(l));
            assert_eq!(half.kernel_row(l).unwrap(), kk.row(l).unwrap());
            let row = none.kernel_row(l).unwrap();
            assert!(row.iter().enumerate().all(|(j, &k)| k == (j == l) as u8 as f32));
            // The cap: at most 0.5 pseudo-observations, the same prior mean.
            let (a, b) = full.prior(l).unwrap();
            let (ca, cb) = capped.prior(l).unwrap();
            assert!((ca - 1.0) + (cb - 1.0) <= 0.5 + 1e-12);
            if (a - 1.0) + (b - 1.0) > 0.5 {
                let m = |a: f64, b: f64| (a - 1.0) / (a + b - 2.0);
                assert!((m(a, b) - m(ca, cb)).abs() < 1e-12);
            } else {
                assert_eq!((a, b), (ca, cb));
            }
            assert_eq!(capped.kernel_row(l), full.kernel_row(l));
        }
        // Precomputed distances give the same models, bit for bit, at any bandwidths.
        let d = PriorDistances::new(&cands, &priors).unwrap();
        assert_eq!(ArmModel::from_distances(&cands, &d, &bw, Sharing::PAPER).unwrap(), full);
        assert_eq!(ArmModel::from_distances(&cands, &d, &bw, sh(0.5, inf)).unwrap(), half);
        assert_eq!(ArmModel::from_distances(&cands, &d, &bw, sh(1.0, 0.5)).unwrap(), capped);
        let wide = Bandwidths { grasp: 0.5, gradient: 20.0, shape: 0.3 };
        // And the kernel entries are the one-pair kernel's.
        let k = d.kernel(&wide).unwrap();
        let flat: Vec<_> = priors.iter().flat_map(|o| o.features.grasps.iter()).collect();
        for (l, g) in cands.grasps.iter().enumerate() {
            for (p, h) in flat.iter().enumerate() {
                let want = crate::planner::kernel::kernel(
                    g,
                    &cands.embedding,
                    h,
                    &priors[0].features.embedding,
                    &wide,
                );
                assert_eq!(k.get(l, p).unwrap(), want as f32);
            }
        }
        // A narrower kernel shares less: every off-diagonal entry shrinks.
        let (f, h) = (full.kernel_row(0).unwrap(), half.kernel_row(0).unwrap());
        assert!(f[1] > h[1] && h[1] > 0.0, "{f:?} {h:?}");
        for bad in
            [sh(-0.1, inf), sh(1.5, inf), sh(f64::NAN, inf), sh(1.0, -1.0), sh(1.0, f64::NAN)]
        {
            assert!(ArmModel::from_features_scaled(&cands, &priors, &bw, bad).is_err());
        }
    }

    #[test]
    fn bad_models_are_clean_errors() {
        let bw = Bandwidths::default();
        assert_eq!(
            ArmModel::from_features(&ObjectFeatures::default(), &[], &bw),
            Err(PlanError::NoCandidates)
        );
        assert_eq!(ArmModel::independent(0), Err(PlanError::NoCandidates));
        let independent = ArmModel::independent(3).unwrap();
        assert_eq!((independent.arms(), independent.kernel_row(0)), (3, None));
        let kk = candidate_kernel(&object(&[0.0, 0.01]), &bw).unwrap();
        assert!(matches!(
            ArmModel::new(kk.clone(), vec![1.0, 0.5], vec![1.0, 1.0]),
            Err(PlanError::BadPrior { arm: 1, .. })
        ));
        assert!(matches!(
            ArmModel::new(kk, vec![1.0], vec![1.0, 1.0]),
            Err(PlanError::LengthMismatch { what: "alpha0", .. })
        ));
    }
}

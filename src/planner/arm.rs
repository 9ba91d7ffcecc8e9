//! [`ArmModel`]: the correlation structure of one plan, the `K x K` kernel among the candidate
//! grasps and their prior Beta parameters (paper eqs. VI.2 - VI.3). Built from features by
//! [`ArmModel::from_features`] on the kernels of [`super::kernel`], or with independent arms for
//! the baselines; validated on construction and then only read by the [`super::bandit::Planner`].

// Negated comparisons (`!(a > b)`) are deliberate: they are true for NaN too.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::PlanError;
use super::kernel::{
    Bandwidths, KernelMatrix, ObjectFeatures, PriorObject, candidate_kernel, prior_counts,
    prior_kernel,
};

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
    /// priors: the candidate kernel uses `C_g` and `C_d` times `update_scale` (at most 1), while
    /// the priors keep `bw`. `update_scale` 1 is [`ArmModel::from_features`]; 0 shares nothing
    /// (each pull updates its own arm only, over Dex-Net's priors). The scale is chosen by the
    /// bandit's simulated outcome on validation objects (`pipeline::experiment`), separately from
    /// the prior bandwidths fitted by likelihood, which is what keeps the policy from ending
    /// below Thompson sampling when the fitted kernel pools too widely for updates.
    pub fn from_features_scaled(
        cands: &ObjectFeatures,
        priors: &[PriorObject],
        bw: &Bandwidths,
        update_scale: f64,
    ) -> Result<ArmModel, PlanError> {
        if !(0.0..=1.0).contains(&update_scale) {
            return Err(PlanError::BadUpdateScale(update_scale));
        }
        if update_scale == 1.0 {
            return ArmModel::from_features(cands, priors, bw);
        }
        let kp = prior_kernel(cands, priors, bw)?;
        let pf: Vec<f64> = priors.iter().flat_map(|o| o.pf.iter().copied()).collect();
        let (alpha, beta) = prior_counts(&kp, &pf)?;
        let kk = if update_scale == 0.0 {
            KernelMatrix::identity(cands.grasps.len())
        } else {
            let narrow = Bandwidths {
                grasp: bw.grasp * update_scale,
                gradient: bw.gradient * update_scale,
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
    fn a_narrower_update_kernel_keeps_the_priors() {
        let bw = Bandwidths { grasp: 0.05, gradient: 2.0, shape: 1.0 };
        let cands = object(&[0.0, 0.01, 0.03, 0.06]);
        let priors = vec![PriorObject { features: object(&[0.0, 0.05]), pf: vec![0.9, 0.1] }];
        let full = ArmModel::from_features(&cands, &priors, &bw).unwrap();
        assert_eq!(ArmModel::from_features_scaled(&cands, &priors, &bw, 1.0).unwrap(), full);
        let none = ArmModel::from_features_scaled(&cands, &priors, &bw, 0.0).unwrap();
        let half = ArmModel::from_features_scaled(&cands, &priors, &bw, 0.5).unwrap();
        let narrow = Bandwidths { grasp: 0.025, gradient: 1.0, shape: 1.0 };
        let kk = candidate_kernel(&cands, &narrow).unwrap();
        for l in 0..4 {
            // Same priors at every scale.
            assert_eq!(none.prior(l), full.prior(l));
            assert_eq!(half.prior(l), full.prior(l));
            assert_eq!(half.kernel_row(l).unwrap(), kk.row(l).unwrap());
            let row = none.kernel_row(l).unwrap();
            assert!(row.iter().enumerate().all(|(j, &k)| k == (j == l) as u8 as f32));
        }
        // A narrower kernel shares less: every off-diagonal entry shrinks.
        let (f, h) = (full.kernel_row(0).unwrap(), half.kernel_row(0).unwrap());
        assert!(f[1] > h[1] && h[1] > 0.0, "{f:?} {h:?}");
        for bad in [-0.1, 1.5, f64::NAN] {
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

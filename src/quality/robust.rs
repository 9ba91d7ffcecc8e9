//! Robust force closure (DESIGN 2.4): P_F estimated by Monte Carlo over object pose, gripper pose
//! and friction. Each sample perturbs the grasp, closes the jaws afresh on the SDF from full
//! opening, finds both contacts, and tests force closure with the perturbed friction.
//!
//! Noise model (the paper's "variances" taken as standard deviations): object pose and gripper
//! pose each get an se(3) perturbation `exp(xi)`, `xi = (t, w)` with `t ~ N(0, sigma_t^2 I)` and
//! `w ~ N(0, sigma_r^2 I)`; the friction coefficient gets `N(0, sigma_gamma^2)` and is clipped at
//! 0. The object perturbation moves the object under a fixed gripper, so in the object's frame
//! the grasp is carried by its inverse; the gripper perturbation acts in the gripper's own frame
//! (origin at the jaw centre, x along the closing axis).

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use super::wrench::WrenchParams;
use crate::grasp::{Grasp, Gripper, close_jaws};
use crate::math::{Matrix3, Point3, Real, Vector3, tangent_basis};
use crate::sdf::{GridValues, SdfView};

/// Standard deviations of the perturbations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Uncertainty {
    /// Translation, metres (object and gripper pose).
    pub sigma_translation: Real,
    /// Rotation, radians (object and gripper pose).
    pub sigma_rotation: Real,
    /// Friction coefficient.
    pub sigma_friction: Real,
}

impl Default for Uncertainty {
    fn default() -> Self {
        Uncertainty { sigma_translation: 0.005, sigma_rotation: 0.1, sigma_friction: 0.1 }
    }
}

impl Uncertainty {
    /// No noise at all: P_F becomes the deterministic force closure of the grasp.
    pub const NONE: Uncertainty =
        Uncertainty { sigma_translation: 0.0, sigma_rotation: 0.0, sigma_friction: 0.0 };
}

/// Everything one quality evaluation needs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RobustParams {
    /// N: Monte Carlo samples per grasp.
    pub samples: usize,
    /// Mean friction coefficient mu.
    pub friction: Real,
    pub uncertainty: Uncertainty,
    pub wrench: WrenchParams,
    pub gripper: Gripper,
}

/// The se(3) exponential map: rotation `exp([w]x)` and translation `V t`.
pub fn se3_exp(t: &Vector3, w: &Vector3) -> (Matrix3, Vector3) {
    let theta = w.norm();
    let wx = w.cross_matrix();
    let r = *nalgebra::Rotation3::new(*w).matrix();
    let v = if theta < 1e-9 {
        Matrix3::identity() + wx * 0.5
    } else {
        let t2 = theta * theta;
        Matrix3::identity()
            + wx * ((1.0 - theta.cos()) / t2)
            + wx * wx * ((theta - theta.sin()) / (t2 * theta))
    };
    (r, v * t)
}

fn normal3<R: Rng>(rng: &mut R, sigma: Real) -> Vector3 {
    let mut n = || -> Real { StandardNormal.sample(rng) };
    Vector3::new(n(), n(), n()) * sigma
}

/// Draws one perturbed grasp (in the object's frame) and friction coefficient.
pub fn perturb<R: Rng>(
    grasp: &Grasp,
    friction: Real,
    u: &Uncertainty,
    rng: &mut R,
) -> (Grasp, Real) {
    let (g, mu, _) = perturb_pose(grasp, friction, u, rng);
    (g, mu)
}

/// [`perturb`] (the same draws from `rng`, so the same stream) and the rotation, in the object's
/// frame, that carries the unperturbed gripper's directions to the perturbed ones: a hand posed
/// `rot` about the grasp is posed `turn * rot` about the perturbed grasp.
pub fn perturb_pose<R: Rng>(
    grasp: &Grasp,
    friction: Real,
    u: &Uncertainty,
    rng: &mut R,
) -> (Grasp, Real, Matrix3) {
    // Object pose: world_from_obj = exp(xi_o); the grasp seen from the moved object.
    let (r_o, t_o) = se3_exp(&normal3(rng, u.sigma_translation), &normal3(rng, u.sigma_rotation));
    // Gripper pose, in the gripper's frame [axis, t1, t2] at the jaw centre.
    let (r_g, t_g) = se3_exp(&normal3(rng, u.sigma_translation), &normal3(rng, u.sigma_rotation));
    let df: Real = StandardNormal.sample(rng);
    let (t1, t2) = tangent_basis(&grasp.axis);
    let frame = Matrix3::from_columns(&[grasp.axis, t1, t2]);
    let center_w = grasp.center + frame * t_g;
    let axis_w = frame * (r_g * Vector3::x());
    let center = Point3::from(r_o.transpose() * (center_w.coords - t_o));
    let axis = (r_o.transpose() * axis_w).normalize();
    let turn = r_o.transpose() * frame * r_g * frame.transpose();
    (Grasp { center, axis }, (friction + u.sigma_friction * df).max(0.0), turn)
}

/// One binary quality sample: perturb, close the jaws, test force closure. A perturbed grasp
/// whose jaws miss the object or collide with it on opening counts as a failure.
pub fn sample_closure<V: ?Sized + GridValues, R: Rng>(
    sdf: &SdfView<'_, V>,
    grasp: &Grasp,
    params: &RobustParams,
    rng: &mut R,
) -> bool {
    let (g, mu) = perturb(grasp, params.friction, &params.uncertainty, rng);
    match close_jaws(sdf, &g, &params.gripper) {
        Ok([a, b]) => super::grasp_force_closure(&a, &b, mu, &params.wrench).unwrap_or(false),
        Err(_) => false,
    }
}

/// Z successes out of N = `params.samples` perturbed samples.
pub fn robust_closure<V: ?Sized + GridValues, R: Rng>(
    sdf: &SdfView<'_, V>,
    grasp: &Grasp,
    params: &RobustParams,
    rng: &mut R,
) -> (u32, u32) {
    let mut z = 0;
    for _ in 0..params.samples {
        z += sample_closure(sdf, grasp, params, rng) as u32;
    }
    (z, params.samples as u32)
}

/// Robustness with the hand: Z of N samples where the perturbed hand reaches the grasp
/// (`reaches(perturbed grasp, turn)` with `turn` from [`perturb_pose`]) and the jaws then close in
/// force closure. It draws the same stream as [`robust_closure`], so with a `reaches` that is
/// always true the two agree sample for sample.
///
/// `known`: [`robust_closure`]'s count for the same grasp, parameters and stream, when the
/// caller has it (the quality stage's label). Then only the smaller of the two groups is
/// closed: the samples the hand misses (those that would have held are taken off `known`) or
/// those it reaches (counted), each group until `known` of it hold; and with `known` 0 nothing
/// runs. Without it, the samples the hand reaches are closed and counted. Every way gives the
/// same answer; `reaches` runs for every sample unless `known` is 0.
pub fn robust_closure_with_hand<V: ?Sized + GridValues, R: Rng>(
    sdf: &SdfView<'_, V>,
    grasp: &Grasp,
    params: &RobustParams,
    rng: &mut R,
    reaches: impl Fn(&Grasp, &Matrix3) -> bool,
    known: Option<u32>,
) -> (u32, u32) {
    let n = params.samples as u32;
    // No sample holds: none can hold with the hand either, whatever it reaches.
    if known == Some(0) {
        return (0, n);
    }
    let holds = |g: &Grasp, mu: Real| match close_jaws(sdf, g, &params.gripper) {
        Ok([a, b]) => super::grasp_force_closure(&a, &b, mu, &params.wrench).unwrap_or(false),
        Err(_) => false,
    };
    let draws: Vec<(Grasp, Real, bool)> = (0..params.samples)
        .map(|_| {
            let (g, mu, turn) = perturb_pose(grasp, params.friction, &params.uncertainty, rng);
            let reached = reaches(&g, &turn);
            (g, mu, reached)
        })
        .collect();
    let count = |reached: bool, most: u32| {
        let mut z = 0;
        for (g, mu, _) in draws.iter().filter(|d| d.2 == reached) {
            if z >= most {
                break;
            }
            z += holds(g, *mu) as u32;
        }
        z
    };
    let z = match known {
        // The known count splits into the samples the hand reaches and those it misses: close
        // the smaller group (at most `k` of either can hold).
        Some(k) => {
            let missed = draws.iter().filter(|d| !d.2).count();
            if 2 * missed <= draws.len() {
                k.saturating_sub(count(false, k))
            } else {
                count(true, k)
            }
        }
        None => count(true, n),
    };
    (z, n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sdf::{SdfParams, compute};
    use rand::SeedableRng;

    fn box_mesh(h: [Real; 3]) -> crate::mesh::TriMesh {
        let mut v = Vec::new();
        for i in 0..8 {
            v.push(Point3::new(
                if i & 1 == 0 { -h[0] } else { h[0] },
                if i & 2 == 0 { -h[1] } else { h[1] },
                if i & 4 == 0 { -h[2] } else { h[2] },
            ));
        }
        let f = vec![
            [0, 2, 1],
            [1, 2, 3],
            [4, 5, 6],
            [5, 7, 6],
            [0, 1, 4],
            [1, 5, 4],
            [2, 6, 3],
            [3, 6, 7],
            [0, 4, 2],
            [2, 4, 6],
            [1, 3, 5],
            [3, 7, 5],
        ];
        crate::mesh::TriMesh::new(v, f)
    }

    fn params(u: Uncertainty) -> RobustParams {
        RobustParams {
            samples: 200,
            friction: 0.5,
            uncertainty: u,
            wrench: WrenchParams::new(Point3::origin(), 0.06),
            gripper: Gripper::default(),
        }
    }

    #[test]
    fn the_hand_aware_count_draws_the_same_samples() {
        let grid =
            compute(&box_mesh([0.03, 0.02, 0.04]), &SdfParams { dim: 40, padding: 5 }).unwrap();
        let view = grid.view();
        let g = Grasp { center: Point3::origin(), axis: Vector3::x() };
        let p = RobustParams { samples: 60, ..params(Uncertainty::default()) };
        let mut a = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut b = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let plain = robust_closure(&view, &g, &p, &mut a);
        assert!(plain.0 > 0);
        assert_eq!(robust_closure_with_hand(&view, &g, &p, &mut b, |_, _| true, None), plain);
        let mut c = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        assert_eq!(robust_closure_with_hand(&view, &g, &p, &mut c, |_, _| false, None), (0, 60));
        // Given the plain count, closing only the samples the hand misses gives the same count
        // as closing those it reaches, for a hand that misses about half of them.
        let half = |q: &Grasp, _: &Matrix3| q.center.x > 0.0;
        let mut d = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut e = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let direct = robust_closure_with_hand(&view, &g, &p, &mut d, half, None);
        assert!(direct.0 > 0 && direct.0 < plain.0, "{direct:?} of {plain:?}");
        assert_eq!(robust_closure_with_hand(&view, &g, &p, &mut e, half, Some(plain.0)), direct);
        // The turn is a rotation carrying the grasp's axis onto the perturbed one.
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        for _ in 0..20 {
            let (q, _, turn) = perturb_pose(&g, 0.5, &Uncertainty::default(), &mut r);
            assert!((turn * g.axis - q.axis).norm() < 1e-12);
            assert!((turn.transpose() * turn - Matrix3::identity()).norm() < 1e-12);
            assert!((turn.determinant() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn se3_exp_is_a_rigid_motion_and_small_at_zero() {
        let (r, t) = se3_exp(&Vector3::new(0.01, -0.02, 0.03), &Vector3::new(0.3, -0.1, 0.2));
        assert!((r.determinant() - 1.0).abs() < 1e-12);
        assert!((r * r.transpose() - Matrix3::identity()).norm() < 1e-12);
        assert!((t.norm() - 0.0374).abs() < 0.005);
        let (r0, t0) = se3_exp(&Vector3::new(0.01, 0.0, 0.0), &Vector3::zeros());
        assert_eq!(r0, Matrix3::identity());
        assert!((t0 - Vector3::new(0.01, 0.0, 0.0)).norm() < 1e-15);
    }

    #[test]
    fn without_noise_pf_is_the_deterministic_closure() {
        let grid =
            compute(&box_mesh([0.03, 0.02, 0.04]), &SdfParams { dim: 60, padding: 5 }).unwrap();
        let view = grid.view();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let across = Grasp { center: Point3::origin(), axis: Vector3::x() };
        assert_eq!(
            robust_closure(&view, &across, &params(Uncertainty::NONE), &mut rng),
            (200, 200)
        );
        // An axis outside both friction cones is never in closure.
        let tilted =
            Grasp { center: Point3::origin(), axis: Vector3::new(1.0, 0.0, 1.2).normalize() };
        assert_eq!(robust_closure(&view, &tilted, &params(Uncertainty::NONE), &mut rng).0, 0);
    }

    #[test]
    fn a_grasp_across_the_middle_beats_one_near_a_corner() {
        let grid =
            compute(&box_mesh([0.03, 0.02, 0.04]), &SdfParams { dim: 60, padding: 5 }).unwrap();
        let view = grid.view();
        let p = params(Uncertainty::default());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let middle = robust_closure(
            &view,
            &Grasp { center: Point3::origin(), axis: Vector3::x() },
            &p,
            &mut rng,
        )
        .0;
        let corner = robust_closure(
            &view,
            &Grasp { center: Point3::new(0.0, 0.017, 0.037), axis: Vector3::x() },
            &p,
            &mut rng,
        )
        .0;
        assert!(middle > corner + 40, "middle {middle}/200, corner {corner}/200");
    }

    #[test]
    fn pf_approaches_the_deterministic_answer_as_noise_vanishes() {
        let grid =
            compute(&box_mesh([0.03, 0.02, 0.04]), &SdfParams { dim: 60, padding: 5 }).unwrap();
        let view = grid.view();
        let g = Grasp { center: Point3::new(0.0, 0.01, 0.0), axis: Vector3::x() };
        let mut last = 0;
        for scale in [1.0, 0.3, 0.1, 0.01] {
            let u = Uncertainty {
                sigma_translation: 0.005 * scale,
                sigma_rotation: 0.1 * scale,
                sigma_friction: 0.1 * scale,
            };
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
            let z = robust_closure(&view, &g, &params(u), &mut rng).0;
            assert!(z + 10 >= last, "P_F fell from {last} to {z} as noise shrank to {scale}");
            last = z;
        }
        assert_eq!(last, 200);
    }
}

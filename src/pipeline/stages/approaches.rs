//! The approach stage: for every grasp, the collision-free approach directions of the build's
//! gripper (`--gripper`, [`crate::gripper`]) around its closing axis, the best of them, whether
//! the grasp fits the gripper's opening, and, for a real hand, robustness with the hand: P_F
//! where a sample also fails when the perturbed hand collides with the object on its approach.
//! Objects run one at a time, their grasps in parallel; the records go into `approaches`.
//!
//! The hand-aware P_F lives here, not in the quality stage, so that `generic`'s labels stay
//! byte-identical and the grasp records (frozen) need no gripper: it redraws the quality stage's
//! own perturbations (same random stream, `quality::robust::robust_closure_with_hand`): a
//! sample succeeds with the hand when it succeeds in the quality stage (the jaws closing from
//! the grasp set's width, as there) and the hand, posed at the grasp's best approach and carried
//! by the sample's perturbation, reaches it without collision. So hand-aware P_F is never above
//! P_F, and with the stored labels only the samples the hand misses need closing again.

use rayon::prelude::*;

use crate::gripper::HandModel;
use crate::gripper::approach::{self, ApproachParams, HandSamples};
use crate::math::{Point3, Real, Vector3};
use crate::pipeline::options::{BuildOptions, object_rng};
use crate::pipeline::stage::{Inputs, Needs, Provenance, Shape, Stage, StageError};
use crate::quality::WrenchParams;
use crate::quality::robust::{self, RobustParams, Uncertainty};
use crate::records::v2::{
    ApproachParamsRecord, ApproachRecord, ApproachSetRecord, GraspRecord, GraspSetRecord,
    ObjectRecord, QualityParamsRecord,
};
use crate::sdf::{GridValues, SdfView};
use crate::store::{ReadTx, Store, StoreError, WriteTx};

/// Bump when the approach search or the hand-aware P_F changes.
///
/// 2: the hand-aware count closes the jaws as the quality stage does (from the grasp set's
/// `max_width`, 1 closed them from the hand's opening), so it is the quality stage's count less
/// the samples the hand does not reach.
pub const APPROACH_ALGORITHM: u32 = 2;

/// The ideal jaws' records (every angle free, no hand-aware P_F) are what algorithm 1 made, so
/// they keep its number and stay current.
const IDEAL_ALGORITHM: u32 = 1;

pub struct Approaches;

/// What the approach records of a build with `opts` depend on. The ideal jaws compute no
/// hand-aware P_F, so their records do not depend on the quality settings.
pub fn params(opts: &BuildOptions) -> ApproachParamsRecord {
    let hand = &opts.hand;
    let ideal = hand.is_ideal();
    let q = &opts.quality;
    let pick = |x: f64| if ideal { 0.0 } else { x };
    ApproachParamsRecord {
        gripper: hand.name.clone(),
        gripper_hash: blake3::Hash::from(hand.hash()).to_hex().to_string(),
        opening: hand.opening(opts.gripper.max_width),
        tcp: hand.tcp.into(),
        angles: opts.approach.angles,
        margin: opts.approach.margin,
        standoff: opts.approach.standoff,
        samples: if ideal { 0 } else { q.samples as u32 },
        friction: pick(opts.sampler.friction),
        facets: if ideal { 0 } else { q.facets as u32 },
        sigma_translation: pick(q.uncertainty.sigma_translation),
        sigma_rotation: pick(q.uncertainty.sigma_rotation),
        sigma_friction: pick(q.uncertainty.sigma_friction),
        seed: if ideal { 0 } else { opts.seed },
        algorithm: if ideal { IDEAL_ALGORITHM } else { APPROACH_ALGORITHM },
    }
}

/// BLAKE3 over what the approaches of a grasp set depend on (the record's `grasps_hash`).
pub fn grasps_hash(grasps: &[GraspRecord]) -> [u8; 32] {
    crate::records::v2::approach_grasps_hash(grasps)
}

/// The approaches of every grasp of one object. Grasps run in parallel, each a pure function of
/// its geometry, the grid and its own random stream, so the result does not depend on threads.
///
/// The hand-aware count redraws the quality stage's samples and closes the jaws as it does
/// (from the grasp set's `max_width`). When the set carries the quality stage's labels made with
/// the same settings, each sample's closure is already counted there: only the samples the hand
/// does not reach are closed again, to take them off. Otherwise every sample the hand reaches is
/// closed. Both give the same count.
pub fn approach_set<V: ?Sized + GridValues + Sync>(
    view: &SdfView<'_, V>,
    hand: &HandModel,
    set: &GraspSetRecord,
    content_hash: &[u8; 32],
    torque_scale: Real,
    want: &ApproachParamsRecord,
) -> ApproachSetRecord {
    let grasps = &set.grasps;
    let search =
        ApproachParams { angles: want.angles, margin: want.margin, standoff: want.standoff };
    let samples = HandSamples::new(hand, want.opening, &search);
    let field = approach::BoundedGrid::new(*view, !samples.is_empty());
    let wrench = WrenchParams {
        cone_facets: want.facets.max(1) as usize,
        ..WrenchParams::new(Point3::origin(), torque_scale)
    };
    let robust_params = RobustParams {
        samples: want.samples as usize,
        friction: want.friction,
        uncertainty: Uncertainty {
            sigma_translation: want.sigma_translation,
            sigma_rotation: want.sigma_rotation,
            sigma_friction: want.sigma_friction,
        },
        wrench,
        gripper: crate::grasp::Gripper { max_width: set.params.max_width },
    };
    let labels = set
        .quality
        .as_ref()
        .filter(|q| labels_match(&q.params, want, torque_scale) && q.labels.len() == grasps.len())
        .map(|q| &q.labels[..]);
    let approaches = grasps
        .par_iter()
        .enumerate()
        .map(|(n, g)| {
            let (center, axis) = (Vector3::from(g.center), Vector3::from(g.axis));
            let a =
                approach::search(&field, &samples, want.opening, &center, &axis, g.width, &search);
            let (mut hand_successes, hand_samples) = (0, want.samples);
            if let Some(best) = a.best
                && want.samples > 0
            {
                let dir = approach::approach_at(&center, &axis, best, want.angles);
                let rot = approach::hand_rotation(&axis, &dir);
                let grasp = crate::grasp::Grasp { center: Point3::from(center), axis };
                let mut rng = object_rng(want.seed, content_hash, "quality", g.id as u64);
                let hint = std::cell::Cell::new(0);
                let reaches = |p: &crate::grasp::Grasp, turn: &crate::math::Matrix3| {
                    !samples.collides_hinted(&field, &p.center, &(turn * rot), want.margin, &hint)
                };
                hand_successes = robust::robust_closure_with_hand(
                    view,
                    &grasp,
                    &robust_params,
                    &mut rng,
                    reaches,
                    labels.map(|l| l[n].successes),
                )
                .0;
            }
            ApproachRecord {
                free: a.free,
                best: a.best,
                clearance: a.clearance as f32,
                fits: a.fits,
                hand_successes,
                hand_samples,
            }
        })
        .collect();
    ApproachSetRecord {
        params: want.clone(),
        content_hash: *content_hash,
        grasps_hash: grasps_hash(grasps),
        approaches,
    }
}

/// True when quality labels made with `q` drew and closed the same samples the hand-aware
/// count of `want` draws (an object's torque scale included).
fn labels_match(q: &QualityParamsRecord, want: &ApproachParamsRecord, torque_scale: Real) -> bool {
    q.algorithm == super::quality::QUALITY_ALGORITHM
        && q.samples == want.samples
        && q.friction == want.friction
        && q.facets == want.facets.max(1)
        && q.sigma_translation == want.sigma_translation
        && q.sigma_rotation == want.sigma_rotation
        && q.sigma_friction == want.sigma_friction
        && q.seed == want.seed
        && q.torque_scale == torque_scale
}

impl Stage for Approaches {
    type Params = ApproachParamsRecord;
    /// The hand, checked once per run.
    type Ctx = HandModel;
    type Output = ApproachSetRecord;

    fn name(&self) -> &'static str {
        "approaches"
    }
    fn shape(&self) -> Shape {
        Shape::OneAtATime
    }
    fn needs(&self) -> Needs {
        Needs { mesh: true, sdf: true, grasps: true }
    }
    fn params(&self, opts: &BuildOptions) -> ApproachParamsRecord {
        params(opts)
    }
    fn prepare(&self, _: &Store, opts: &BuildOptions) -> Result<HandModel, StageError> {
        Ok(opts.hand.clone())
    }
    fn keys(&self, r: &ReadTx) -> Result<Vec<String>, StoreError> {
        r.approach_keys()
    }
    fn stored(
        &self,
        r: &ReadTx,
        key: &str,
    ) -> Result<Option<Provenance<ApproachParamsRecord>>, StoreError> {
        Ok(r.approaches(key)?.map(|a| Provenance {
            content_hash: a.content_hash,
            params: a.params,
            upstream: a.grasps_hash.to_vec(),
        }))
    }
    /// Ready once the object has grasps of its current content; current while they are the same.
    fn upstream(&self, r: &ReadTx, o: &ObjectRecord) -> Result<Option<Vec<u8>>, StoreError> {
        Ok(match r.grasps(&o.key) {
            Ok(Some(set)) if set.content_hash == o.content_hash => {
                Some(grasps_hash(&set.grasps).to_vec())
            }
            _ => None,
        })
    }
    fn compute(
        &self,
        hand: &HandModel,
        want: &ApproachParamsRecord,
        input: &Inputs<'_>,
    ) -> Result<ApproachSetRecord, StageError> {
        let set = input.grasps()?;
        let scale = super::quality::torque_scale(input.mesh()?);
        Ok(approach_set(&input.sdf()?, hand, set, &input.content_hash, scale, want))
    }
    fn put(
        &self,
        tx: &mut WriteTx<'_>,
        key: &str,
        out: &ApproachSetRecord,
    ) -> Result<(), StoreError> {
        tx.put_approaches(key, out)
    }
}

//! Planning on stored objects (DESIGN 2.7): gathering the planner's inputs from the store — each
//! candidate grasp's features, the object's embedding, the M nearest objects' grasps and P_F —
//! and the reward source, one perturbed force-closure sample exactly as the quality stage draws
//! them. The bandit itself is `crate::planner`, which knows nothing of the store.

use std::sync::Arc;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::build::object_rng;
use super::index::Similarity;
use crate::grasp::{Grasp, Gripper};
use crate::math::{Point3, Vector3};
use crate::planner::bandit::{ArmModel, Planner, Ranked};
use crate::planner::kernel::{Bandwidths, GraspFeatures, ObjectFeatures, PriorObject};
use crate::planner::{PlanError, Policy, RewardSource};
use crate::quality::WrenchParams;
use crate::quality::robust::{self, RobustParams, Uncertainty};
use crate::records::v1::{GraspRecord, QualityParamsRecord};
use crate::sdf::{GridValues, SdfView};
use crate::store::{ReadTx, StoreError};

/// `meta` key of the fitted bandwidths (JSON `{"grasp", "gradient", "shape", ...}`).
pub const BANDWIDTHS_KEY: &str = "planner_bandwidths";

/// Why a plan could not be set up.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlanSetupError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error(transparent)]
    Plan(#[from] PlanError),
    #[error("no object {0}; `dexnet ls` lists the keys")]
    NoObject(String),
    #[error("object {key} has no {what} yet: run `dexnet build`")]
    Missing { key: String, what: &'static str },
    #[error(
        "the stored bandwidths are unreadable ({0}); run `dexnet experiment` to fit them again"
    )]
    Bandwidths(String),
}

/// Everything the planner needs of one stored object.
#[derive(Clone, Debug)]
pub struct PlanObject {
    pub key: String,
    pub category: Option<String>,
    pub content_hash: [u8; 32],
    pub grasps: Vec<GraspRecord>,
    /// Candidate features, one per grasp (zero gradients where the features failed).
    pub features: ObjectFeatures,
    /// Grasps whose features were computed.
    pub valid: Vec<bool>,
    /// Stored `(Z, N)` per grasp, when labelled.
    pub counts: Option<Vec<(u32, u32)>>,
    /// The quality stage's parameters, when labelled.
    pub quality: Option<QualityParamsRecord>,
}

impl PlanObject {
    /// Stored P_F per grasp.
    pub fn pf(&self) -> Option<Vec<f64>> {
        self.counts.as_ref().map(|c| {
            c.iter().map(|&(z, n)| if n == 0 { 0.0 } else { z as f64 / n as f64 }).collect()
        })
    }

    /// As a prior for another object's plan: its valid, labelled grasps.
    pub fn as_prior(&self) -> Option<PriorObject> {
        let counts = self.counts.as_ref()?;
        let mut f =
            ObjectFeatures { embedding: self.features.embedding.clone(), grasps: Vec::new() };
        let mut pf = Vec::new();
        for ((g, &(z, n)), &ok) in self.features.grasps.iter().zip(counts).zip(&self.valid) {
            if ok && n > 0 {
                f.grasps.push(g.clone());
                pf.push(z as f64 / n as f64);
            }
        }
        (!f.grasps.is_empty()).then_some(PriorObject { features: f, pf })
    }
}

/// The planner's features of a grasp set: `phi_g` from the geometry (centre of mass at the
/// canonical origin), `phi_d` from the stored feature values.
pub fn grasp_features(
    grasps: &[GraspRecord],
    values: Option<(&[f32], usize)>,
) -> Vec<GraspFeatures> {
    grasps
        .iter()
        .enumerate()
        .map(|(i, g)| {
            let gradients = match values {
                Some((v, len)) => {
                    v.get(i * len..(i + 1) * len).map_or_else(|| vec![0.0; len], <[f32]>::to_vec)
                }
                None => Vec::new(),
            };
            GraspFeatures::from_geometry(g.center, g.axis, g.contacts, [0.0; 3], gradients)
        })
        .collect()
}

/// Loads one object's planning inputs. `embedding` is its stored 100-d embedding (empty when
/// the object is not indexed: the shape term then compares nothing).
pub fn load_object(
    r: &ReadTx,
    key: &str,
    embedding: Vec<f32>,
) -> Result<PlanObject, PlanSetupError> {
    let o = r.object(key)?.ok_or_else(|| PlanSetupError::NoObject(key.to_string()))?;
    let set = r
        .grasps(key)?
        .filter(|s| s.content_hash == o.content_hash)
        .ok_or_else(|| PlanSetupError::Missing { key: key.to_string(), what: "grasps" })?;
    // Features of other grasps (resampled since) are not these grasps' features.
    let hash = super::features::grasps_hash(&set.grasps);
    let feats = r.features(key)?.filter(|f| {
        f.content_hash == o.content_hash
            && f.valid.len() == set.grasps.len()
            && f.grasps_hash == hash
    });
    let (values, valid) = match &feats {
        Some(f) => (Some((f.values.as_slice(), f.len as usize)), f.valid.clone()),
        None => (None, vec![false; set.grasps.len()]),
    };
    let features = ObjectFeatures { embedding, grasps: grasp_features(&set.grasps, values) };
    let counts =
        set.quality.as_ref().map(|q| q.labels.iter().map(|l| (l.successes, l.samples)).collect());
    Ok(PlanObject {
        key: key.to_string(),
        category: o.category,
        content_hash: o.content_hash,
        counts,
        quality: set.quality.map(|q| q.params),
        grasps: set.grasps,
        features,
        valid,
    })
}

/// The M nearest stored objects to `embedding` that `allow` accepts, as priors (objects with no
/// labelled grasps are skipped).
pub fn priors(
    r: &ReadTx,
    sim: &Similarity,
    embedding: &[f32],
    m: usize,
    exclude: Option<&str>,
    allow: &dyn Fn(&str) -> bool,
) -> Result<Vec<(String, f32, PriorObject)>, PlanSetupError> {
    if m == 0 || embedding.is_empty() {
        return Ok(Vec::new());
    }
    let neighbors = sim.nearest_where(r, embedding, m, exclude, allow).map_err(|e| match e {
        super::index::QueryError::Store(s) => PlanSetupError::Store(s),
        other => PlanSetupError::Store(StoreError::corrupt(
            "similarity",
            crate::store::tables::SIMILARITY_KEY,
            other,
        )),
    })?;
    let mut out = Vec::new();
    for n in neighbors {
        let emb = sim.embedding_of(&n.key).map(<[f32]>::to_vec).unwrap_or_default();
        if let Ok(obj) = load_object(r, &n.key, emb)
            && let Some(p) = obj.as_prior()
        {
            out.push((n.key, n.distance, p));
        }
    }
    Ok(out)
}

/// The stored bandwidths, if `dexnet experiment` has fitted them.
pub fn stored_bandwidths(r: &ReadTx) -> Result<Option<Bandwidths>, PlanSetupError> {
    let Some(text) = r.meta_str(BANDWIDTHS_KEY)? else { return Ok(None) };
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| PlanSetupError::Bandwidths(e.to_string()))?;
    let get = |k: &str| {
        v[k].as_f64().ok_or_else(|| PlanSetupError::Bandwidths(format!("{k} is missing")))
    };
    let bw = Bandwidths { grasp: get("grasp")?, gradient: get("gradient")?, shape: get("shape")? };
    bw.validate()?;
    Ok(Some(bw))
}

/// The quality stage's sampling parameters, rebuilt from a stored label set (or the defaults
/// of a build when the object is not labelled).
pub fn robust_params(
    q: Option<&QualityParamsRecord>,
    torque_scale: f64,
    gripper: Gripper,
) -> RobustParams {
    let d = super::build::QualityOptions::default();
    let (friction, facets, u, torque) = match q {
        Some(q) => (
            q.friction,
            q.facets as usize,
            Uncertainty {
                sigma_translation: q.sigma_translation,
                sigma_rotation: q.sigma_rotation,
                sigma_friction: q.sigma_friction,
            },
            q.torque_scale,
        ),
        None => (
            crate::grasp::antipodal::SamplerParams::default().friction,
            d.facets,
            d.uncertainty,
            torque_scale,
        ),
    };
    let wrench =
        WrenchParams { cone_facets: facets, ..WrenchParams::new(Point3::origin(), torque) };
    RobustParams { samples: 1, friction, uncertainty: u, wrench, gripper }
}

/// One binary quality sample per call: `quality::robust::sample_closure` of the chosen grasp,
/// on its own seeded stream.
pub struct ClosureReward<'a, 'v, V: ?Sized + GridValues> {
    pub view: &'a SdfView<'v, V>,
    pub grasps: Vec<Grasp>,
    pub params: RobustParams,
    pub rng: ChaCha8Rng,
}

impl<'a, 'v, V: ?Sized + GridValues> ClosureReward<'a, 'v, V> {
    pub fn new(
        view: &'a SdfView<'v, V>,
        grasps: &[GraspRecord],
        params: RobustParams,
        rng: ChaCha8Rng,
    ) -> Self {
        let grasps = grasps
            .iter()
            .map(|g| Grasp { center: Point3::from(g.center), axis: Vector3::from(g.axis) })
            .collect();
        ClosureReward { view, grasps, params, rng }
    }
}

impl<V: ?Sized + GridValues> RewardSource for ClosureReward<'_, '_, V> {
    fn sample(&mut self, arm: usize) -> bool {
        match self.grasps.get(arm) {
            Some(g) => robust::sample_closure(self.view, g, &self.params, &mut self.rng),
            None => false,
        }
    }
}

/// The planner's streams for one run: `purpose` names the run (policy, trial), and the
/// planner's choices and the quality samples draw from separate streams.
pub fn run_rngs(seed: u64, content_hash: &[u8; 32], purpose: &str) -> (ChaCha8Rng, ChaCha8Rng) {
    (
        object_rng(seed, content_hash, &format!("plan/{purpose}/choices"), 0),
        object_rng(seed, content_hash, &format!("plan/{purpose}/samples"), 0),
    )
}

/// Runs `iterations` steps of `policy` and returns the ranked arms, best first. `on_step` sees
/// the planner after each iteration (the experiment records the best arm there).
pub fn run_plan(
    policy: Policy,
    model: Arc<ArmModel>,
    rng: ChaCha8Rng,
    reward: &mut impl RewardSource,
    iterations: usize,
    mut on_step: impl FnMut(usize, &mut Planner<ChaCha8Rng>),
) -> Vec<Ranked> {
    let mut p = Planner::new(policy, model, rng);
    for t in 0..iterations {
        p.step(reward);
        on_step(t, &mut p);
    }
    p.ranked()
}

/// A seeded generator for tests and tools that need one outside the object streams.
pub fn seeded(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

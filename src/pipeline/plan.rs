//! Planning on stored objects (DESIGN 2.7): gathering the planner's inputs from the store — each
//! candidate grasp's features, the object's embedding, the M nearest objects' grasps and P_F —
//! and the reward source, one perturbed force-closure sample exactly as the quality stage draws
//! them. The bandit itself is `crate::planner`, which knows nothing of the store.

use std::sync::Arc;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::options::object_rng;
use super::similar::Similarity;
use crate::grasp::{Grasp, Gripper};
use crate::math::{Point3, Vector3};
use crate::planner::kernel::{Bandwidths, GraspFeatures, ObjectFeatures, PriorObject};
use crate::planner::{ArmModel, Planner, Ranked, Sharing};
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
    #[error("object {key} has no {what} yet: run `dexnet build`")]
    Missing { key: String, what: &'static str },
    #[error(
        "the stored bandwidths are unreadable ({0}); run `dexnet experiment` to fit them again"
    )]
    Bandwidths(String),
    #[error(transparent)]
    Embed(#[from] super::similar::EmbedFileError),
    #[error(transparent)]
    File(#[from] super::meshfile::MeshFileError),
    #[error("cannot compute the SDF of {key}: {source}")]
    Sdf { key: String, source: crate::sdf::SdfError },
    #[error(
        "database {0} has no similarity index for priors: run `dexnet build`, or plan with --policy thompson"
    )]
    NoPriors(String),
    #[error("no antipodal grasp candidates were found on {0}")]
    NoCandidates(String),
    #[error("object {0} has grasps but no SDF: run `dexnet build`")]
    NoSdf(String),
    #[error("the SDF of {key} is unusable: {source}")]
    BadSdf { key: String, source: crate::sdf::SdfError },
    #[error("--iterations must be at least 1")]
    NoIterations,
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
    let o = r.require_object(key)?;
    let set = r
        .grasps(key)?
        .filter(|s| s.content_hash == o.content_hash)
        .ok_or_else(|| PlanSetupError::Missing { key: key.to_string(), what: "grasps" })?;
    // Features of other grasps (resampled since) are not these grasps' features.
    let hash = super::stages::features::grasps_hash(&set.grasps);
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
        super::similar::QueryError::Store(s) => PlanSetupError::Store(s),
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

/// The stored [`Sharing`]: what `dexnet experiment` chose on its validation objects, or the
/// paper's model (updates through the prior kernel itself, priors uncapped: the behaviour
/// before it was tuned) for what is not stored.
pub fn stored_sharing(r: &ReadTx) -> Result<Sharing, PlanSetupError> {
    let Some(text) = r.meta_str(BANDWIDTHS_KEY)? else { return Ok(Sharing::PAPER) };
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| PlanSetupError::Bandwidths(e.to_string()))?;
    let num = |k: &str, absent: f64| match v.get(k) {
        None | Some(serde_json::Value::Null) => Ok(absent),
        Some(x) => {
            x.as_f64().ok_or_else(|| PlanSetupError::Bandwidths(format!("{k} is not a number")))
        }
    };
    let s = Sharing {
        update_scale: num("update_scale", 1.0)?,
        prior_cap: num("prior_cap", f64::INFINITY)?,
    };
    s.validate()?;
    Ok(s)
}

/// The quality stage's sampling parameters, rebuilt from a stored label set (or the defaults
/// of a build when the object is not labelled).
pub fn robust_params(
    q: Option<&QualityParamsRecord>,
    torque_scale: f64,
    gripper: Gripper,
) -> RobustParams {
    let d = super::options::QualityOptions::default();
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

/// What `dexnet plan` plans on.
#[derive(Clone, Copy, Debug)]
pub enum Target<'a> {
    /// A stored object: its stored grasps (sampled in memory when it has none).
    Key(&'a str),
    /// A mesh file, read as `import` would (`scanned` keeps its scale); the database gives priors.
    File { path: &'a std::path::Path, scanned: bool },
}

/// One plan's settings.
#[derive(Clone, Debug)]
pub struct PlanRequest {
    pub policy: Policy,
    /// T: quality samples to draw.
    pub iterations: usize,
    /// M: nearest stored objects whose grasps give the priors.
    pub neighbors: usize,
    pub seed: u64,
    /// Kernel bandwidths (default: those stored by `dexnet experiment`, else built-in defaults).
    pub bandwidths: Option<Bandwidths>,
    /// K: candidates to sample when the object has none stored (and for a file).
    pub grasps: usize,
}

/// A plan's answer.
#[derive(Debug)]
pub struct PlanResult {
    /// The key, or the file's path.
    pub object: String,
    pub policy: Policy,
    pub iterations: usize,
    pub candidates: Vec<GraspRecord>,
    /// Stored P_F per candidate, when labelled.
    pub stored_pf: Option<Vec<f64>>,
    /// Every arm, best first by its 75% lower confidence bound.
    pub ranked: Vec<Ranked>,
    /// The prior objects used, nearest first, with their distance.
    pub neighbors: Vec<(String, f32)>,
    pub bandwidths: Bandwidths,
    /// How the Dex-Net policy shares evidence ([`stored_sharing`]).
    pub sharing: Sharing,
    /// Wall time of the bandit itself.
    pub seconds: f64,
    /// The convergence curve: the arm the planner would choose (best 75% lower confidence
    /// bound) at up to [`CURVE_POINTS`] evenly spaced iterations, the last included.
    pub curve: Vec<CurvePoint>,
    /// `p_obj = obj_from_file * p_file`: the canonical frame the grasps are in, from the frame
    /// of the mesh file the object came from (the stored object's, or `--mesh`'s).
    pub obj_from_file: Option<crate::math::Matrix4>,
}

/// Most points of a plan's convergence curve.
pub const CURVE_POINTS: usize = 200;

/// One point of a plan's convergence curve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CurvePoint {
    /// Iterations done (1-based).
    pub iteration: usize,
    /// The arm chosen then, and its posterior 75% lower confidence bound and mean.
    pub arm: usize,
    pub lcb: f64,
    pub mean: f64,
}

/// A grasp in the frame of the mesh file: centre, unit closing axis and jaw width in the
/// file's units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FileGrasp {
    pub center: [f64; 3],
    pub axis: [f64; 3],
    pub width: f64,
}

/// Maps a canonical-frame grasp into the file's frame (`obj_from_file` is a similarity: a
/// rotation, a uniform scale and a translation). `None` if the matrix cannot be inverted.
pub fn in_file_frame(obj_from_file: &crate::math::Matrix4, g: &GraspRecord) -> Option<FileGrasp> {
    let file_from_obj = obj_from_file.try_inverse()?;
    let c = file_from_obj * nalgebra::Vector4::new(g.center[0], g.center[1], g.center[2], 1.0);
    let linear = file_from_obj.fixed_view::<3, 3>(0, 0);
    let a = linear * crate::math::Vector3::from(g.axis);
    let stretch = a.norm();
    if !(stretch.is_finite() && stretch > 0.0) {
        return None;
    }
    let a = a / stretch;
    Some(FileGrasp { center: [c.x, c.y, c.z], axis: [a.x, a.y, a.z], width: g.width * stretch })
}

/// Candidates computed in memory: the grid they were found on, and their planning inputs.
struct Fresh {
    grid: crate::sdf::SdfGrid,
    object: PlanObject,
    torque: f64,
}

/// SDF, antipodal grasps and features of `mesh`, none of it stored, with the build's defaults
/// and the build's random streams (the same grasps a build with this seed would store).
fn fresh(
    mesh: &crate::mesh::TriMesh,
    key: &str,
    content_hash: [u8; 32],
    k: usize,
    seed: u64,
    embedding: Vec<f32>,
) -> Result<Fresh, PlanSetupError> {
    let opts = super::options::BuildOptions {
        sampler: crate::grasp::antipodal::SamplerParams {
            num_grasps: k,
            ..crate::grasp::antipodal::SamplerParams::default()
        },
        seed,
        ..super::options::BuildOptions::default()
    };
    let grid = crate::sdf::compute(mesh, &opts.sdf)
        .map_err(|source| PlanSetupError::Sdf { key: key.to_string(), source })?;
    let view = grid.view();
    let set = super::stages::grasps::sample(
        mesh,
        &view,
        &super::stages::grasps::params(&opts),
        content_hash,
    );
    let feats =
        super::stages::features::feature_set(&view, &set.grasps, content_hash, &opts.features);
    let features = ObjectFeatures {
        embedding,
        grasps: grasp_features(&set.grasps, Some((feats.values.as_slice(), feats.len as usize))),
    };
    let object = PlanObject {
        key: key.to_string(),
        category: None,
        content_hash,
        grasps: set.grasps,
        features,
        valid: feats.valid,
        counts: None,
        quality: None,
    };
    Ok(Fresh { grid, object, torque: super::stages::quality::torque_scale(mesh) })
}

/// Plans on one object (DESIGN 2.7) in one snapshot `r` of the database `db`, which is only read.
pub fn plan(
    r: &ReadTx,
    db: &str,
    target: Target<'_>,
    req: &PlanRequest,
) -> Result<PlanResult, PlanSetupError> {
    if req.iterations == 0 {
        return Err(PlanSetupError::NoIterations);
    }
    let sim = Similarity::load(r, db).ok();
    let bandwidths = match req.bandwidths {
        Some(b) => b,
        None => stored_bandwidths(r)?.unwrap_or_default(),
    };
    bandwidths.validate()?;
    let sharing = stored_sharing(r)?;
    let needs_priors = req.policy == Policy::Dexnet && req.neighbors > 0;

    // The object: stored, or computed in memory.
    let obj_from_file;
    let (name, mesh_for_fresh, hash, embedding, exclude) = match target {
        Target::Key(key) => {
            let o = r.require_object(key)?;
            obj_from_file = Some(crate::math::Matrix4::from_row_slice(&o.obj_from_file));
            let emb = sim
                .as_ref()
                .and_then(|s| s.embedding_of(key))
                .map(<[f32]>::to_vec)
                .unwrap_or_default();
            let stored = r
                .grasps(key)?
                .is_some_and(|s| s.content_hash == o.content_hash && !s.grasps.is_empty());
            let mesh = if stored {
                None
            } else {
                Some(r.mesh(key)?.ok_or_else(|| PlanSetupError::Missing {
                    key: key.to_string(),
                    what: "mesh",
                })?)
            };
            (key.to_string(), mesh, o.content_hash, emb, Some(key.to_string()))
        }
        Target::File { path, scanned } => {
            let file = super::meshfile::read(path, scanned)?;
            let what = path.display().to_string();
            let emb = if needs_priors {
                let sim = sim.as_ref().ok_or_else(|| PlanSetupError::NoPriors(db.to_string()))?;
                super::similar::embed_mesh(r, sim, &file.canonical.mesh, &what, db)?
            } else {
                Vec::new()
            };
            obj_from_file = Some(file.canonical.obj_from_file);
            (what, Some(file.canonical.mesh), file.content_hash, emb, None)
        }
    };
    let fresh = match &mesh_for_fresh {
        Some(mesh) => Some(fresh(mesh, &name, hash, req.grasps, req.seed, embedding.clone())?),
        None => None,
    };
    let object = match &fresh {
        Some(f) => f.object.clone(),
        None => load_object(r, &name, embedding.clone())?,
    };
    if object.grasps.is_empty() {
        return Err(PlanSetupError::NoCandidates(name));
    }

    // Priors from the M nearest stored objects.
    let priors = match (&sim, needs_priors) {
        (Some(s), true) => {
            priors(r, s, &object.features.embedding, req.neighbors, exclude.as_deref(), &|_| true)?
        }
        (None, true) => return Err(PlanSetupError::NoPriors(db.to_string())),
        _ => Vec::new(),
    };
    let model = if req.policy == Policy::Dexnet {
        let p: Vec<_> = priors.iter().map(|p| p.2.clone()).collect();
        ArmModel::from_features_scaled(&object.features, &p, &bandwidths, sharing)?
    } else {
        ArmModel::independent(object.grasps.len())?
    };
    let model = Arc::new(model);
    let (choices, samples) = run_rngs(req.seed, &hash, &format!("plan/{}", req.policy.name()));
    let start = std::time::Instant::now();
    let every = req.iterations.div_ceil(CURVE_POINTS).max(1);
    let mut curve = Vec::new();
    let mut record = |t: usize, p: &mut crate::planner::Planner<ChaCha8Rng>| {
        if (t + 1).is_multiple_of(every) || t + 1 == req.iterations {
            let b = p.best();
            curve.push(CurvePoint { iteration: t + 1, arm: b.arm, lcb: b.lcb, mean: b.mean });
        }
    };
    let ranked = match &fresh {
        Some(f) => {
            let params = robust_params(None, f.torque, Gripper::default());
            let view = f.grid.view();
            let mut reward = ClosureReward::new(&view, &object.grasps, params, samples);
            run_plan(req.policy, model, choices, &mut reward, req.iterations, &mut record)
        }
        None => {
            let sdfs = r.sdfs()?;
            let guard = sdfs.get(&name)?.ok_or_else(|| PlanSetupError::NoSdf(name.clone()))?;
            let grid = guard.grid()?;
            let view = grid.view();
            let torque = object.quality.as_ref().map_or_else(
                || {
                    r.mesh(&name)
                        .ok()
                        .flatten()
                        .map_or(1.0, |m| super::stages::quality::torque_scale(&m))
                },
                |q| q.torque_scale,
            );
            let params = robust_params(object.quality.as_ref(), torque, Gripper::default());
            let mut reward = ClosureReward::new(&view, &object.grasps, params, samples);
            run_plan(req.policy, model, choices, &mut reward, req.iterations, &mut record)
        }
    };
    let seconds = start.elapsed().as_secs_f64();
    Ok(PlanResult {
        curve,
        stored_pf: object.pf(),
        object: name,
        policy: req.policy,
        iterations: req.iterations,
        candidates: object.grasps,
        ranked,
        neighbors: priors.into_iter().map(|(k, d, _)| (k, d)).collect(),
        bandwidths,
        sharing,
        seconds,
        obj_from_file,
    })
}

/// The `plan --json` document of a result, with its `top` best grasps: what the command line
/// prints and the Python package returns. Each grasp has its pose in the mesh file's frame and
/// units (`center`, `axis`, `width`, null without a file frame) and in dexnet's canonical frame.
pub fn document(res: &PlanResult, top: usize) -> serde_json::Value {
    use serde_json::json;
    let vec3 = |v: &[f64; 3]| json!([v[0], v[1], v[2]]);
    let rows: Vec<serde_json::Value> = res
        .ranked
        .iter()
        .take(top)
        .map(|a| {
            let g = &res.candidates[a.arm];
            let file = res.obj_from_file.as_ref().and_then(|m| in_file_frame(m, g));
            json!({
                "id": g.id,
                "center": file.map(|f| vec3(&f.center)),
                "axis": file.map(|f| vec3(&f.axis)),
                "width": file.map(|f| f.width),
                "canonical": {"center": vec3(&g.center), "axis": vec3(&g.axis), "width": g.width},
                "lcb": a.lcb,
                "mean": a.mean,
                "stored_pf": res.stored_pf.as_ref().map(|p| p[a.arm]),
            })
        })
        .collect();
    let b = res.bandwidths;
    let neighbors: Vec<_> =
        res.neighbors.iter().map(|(k, d)| json!({"key": k, "distance": d})).collect();
    json!({
        "object": res.object,
        "frame": "file: center, axis and width are in the mesh file's frame and units; canonical: dexnet's",
        "policy": res.policy.name(),
        "iterations": res.iterations,
        "candidates": res.candidates.len(),
        "neighbors": neighbors,
        "bandwidths": {"grasp": b.grasp, "gradient": b.gradient, "shape": b.shape},
        "update_scale": (res.policy == Policy::Dexnet).then_some(res.sharing.update_scale),
        "prior_cap": (res.policy == Policy::Dexnet && res.sharing.prior_cap.is_finite()).then_some(res.sharing.prior_cap),
        "seconds": res.seconds,
        "grasps": rows,
        "curve": res.curve.iter().map(|c| json!({
            "iteration": c.iteration,
            "id": res.candidates[c.arm].id,
            "lcb": c.lcb,
            "mean": c.mean,
            "stored_pf": res.stored_pf.as_ref().map(|p| p[c.arm]),
        })).collect::<Vec<_>>(),
    })
}

//! The build job: compute every missing or outdated stage of every object, in parallel, one
//! write transaction per object and stage, in key order. Killing it loses only the work in
//! flight; the next build picks up where it stopped. Output does not depend on `--jobs`.

use rayon::prelude::*;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::Progress;
use crate::grasp::Gripper;
use crate::grasp::antipodal::{self, SamplerParams};
use crate::math::{Point3, Vector3};
use crate::quality::robust::{self, RobustParams, Uncertainty};
use crate::quality::{Contact, WrenchParams};
use crate::records::v1::{
    GraspParamsRecord, GraspRecord, GraspSetRecord, QualityParamsRecord, QualityRecord,
    QualitySetRecord, SdfParamsRecord, SdfRecord,
};
use crate::sdf::{self, SdfParams};
use crate::store::{Store, StoreError};

/// Bump when the SDF algorithm's output changes: stored grids with another number are rebuilt.
pub const SDF_ALGORITHM: u32 = 1;
/// Bump when the grasp sampler's output changes.
pub const GRASP_ALGORITHM: u32 = 1;
/// Bump when the robust force-closure estimate changes.
pub const QUALITY_ALGORITHM: u32 = 1;

/// The stages `build` knows, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Stage {
    Sdf,
    Grasps,
    Quality,
    Features,
    Embedding,
    Index,
}

impl Stage {
    pub const ALL: &'static [Stage] = &[
        Stage::Sdf,
        Stage::Grasps,
        Stage::Quality,
        Stage::Features,
        Stage::Embedding,
        Stage::Index,
    ];
    pub fn name(self) -> &'static str {
        match self {
            Stage::Sdf => "sdf",
            Stage::Grasps => "grasps",
            Stage::Quality => "quality",
            Stage::Features => "features",
            Stage::Embedding => "embedding",
            Stage::Index => "index",
        }
    }
}

/// Quality-stage settings; the defaults are the paper's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QualityOptions {
    /// N: perturbed samples per grasp.
    pub samples: usize,
    pub uncertainty: Uncertainty,
    /// l: friction cone facets.
    pub facets: usize,
}

impl Default for QualityOptions {
    fn default() -> Self {
        QualityOptions {
            samples: 500,
            uncertainty: Uncertainty::default(),
            facets: crate::quality::DEFAULT_CONE_FACETS,
        }
    }
}

#[derive(Clone, Debug)]
pub struct BuildOptions {
    pub stages: Vec<Stage>,
    pub sdf: SdfParams,
    pub gripper: Gripper,
    pub sampler: SamplerParams,
    pub quality: QualityOptions,
    /// The depthmap window of the features stage.
    pub features: crate::features::DepthmapParams,
    /// `--model PATH`: another CNN for the embedding stage (it becomes the database's model).
    pub model: Option<std::path::PathBuf>,
    /// `--refit-pca`: refit the PCA and rebuild the index even when it is current.
    pub refit_pca: bool,
    /// The build seed: every random stream derives from it and the object's content hash.
    pub seed: u64,
}

impl Default for BuildOptions {
    fn default() -> Self {
        BuildOptions {
            stages: Stage::ALL.to_vec(),
            sdf: SdfParams::default(),
            gripper: Gripper::default(),
            sampler: SamplerParams::default(),
            quality: QualityOptions::default(),
            features: crate::features::DepthmapParams::default(),
            model: None,
            refit_pca: false,
            seed: 0,
        }
    }
}

/// The random stream of one object and purpose: a function of the build seed, the object's
/// content and `purpose` only, so results do not depend on order, threads or shards.
pub fn object_rng(seed: u64, content_hash: &[u8; 32], purpose: &str, index: u64) -> ChaCha8Rng {
    let mut h = blake3::Hasher::new();
    h.update(b"dexnet rng v1\0");
    h.update(purpose.as_bytes());
    h.update(&[0]);
    h.update(&seed.to_le_bytes());
    h.update(content_hash);
    h.update(&index.to_le_bytes());
    ChaCha8Rng::from_seed(*h.finalize().as_bytes())
}

/// One object a stage could not process.
#[derive(Clone, Debug, PartialEq)]
pub struct StageFailure {
    pub key: String,
    pub stage: Stage,
    pub error: String,
}

/// What a build did, per stage.
#[derive(Debug, Default)]
pub struct BuildReport {
    /// (stage, objects computed, objects already up to date)
    pub stages: Vec<(Stage, usize, usize)>,
    pub failed: Vec<StageFailure>,
    /// Stages that could not run at all (e.g. ONNX Runtime missing), with the reason.
    pub errors: Vec<(Stage, String)>,
    /// What the index stage did, when it ran.
    pub index: Option<super::index::RefreshReport>,
}

/// Runs the requested stages on the ambient rayon pool (the caller sets `--jobs`).
pub fn run(
    store: &Store,
    opts: &BuildOptions,
    progress: &dyn Progress,
) -> Result<BuildReport, StoreError> {
    let mut report = BuildReport::default();
    super::shard::record_build_params(store, opts)?;
    for &stage in Stage::ALL.iter().filter(|s| opts.stages.contains(s)) {
        match stage {
            Stage::Sdf => build_sdf(store, opts, progress, &mut report)?,
            Stage::Grasps => build_grasps(store, opts, progress, &mut report)?,
            Stage::Quality => build_quality(store, opts, progress, &mut report)?,
            Stage::Features => super::features::build(store, opts, progress, &mut report)?,
            Stage::Embedding => super::embed::build(store, opts, progress, &mut report)?,
            Stage::Index => build_index(store, opts, &mut report)?,
        }
    }
    Ok(report)
}

/// The index stage; shard files leave it to `merge` (see `pipeline::index`).
fn build_index(
    store: &Store,
    opts: &BuildOptions,
    report: &mut BuildReport,
) -> Result<(), StoreError> {
    if store.read()?.meta_str(super::shard::SHARD_KEY)?.is_some() {
        return Ok(());
    }
    match super::index::refresh_store(store, opts.refit_pca) {
        Ok(r) => {
            report.stages.push((Stage::Index, usize::from(!r.unchanged), usize::from(r.unchanged)));
            report.index = Some(r);
        }
        Err(super::index::IndexStageError::Store(e)) => return Err(e),
        Err(e) => report.errors.push((Stage::Index, e.to_string())),
    }
    Ok(())
}

fn sdf_params_record(p: &SdfParams) -> SdfParamsRecord {
    SdfParamsRecord { dim: p.dim, padding: p.padding, algorithm: SDF_ALGORITHM }
}

fn build_sdf(
    store: &Store,
    opts: &BuildOptions,
    progress: &dyn Progress,
    report: &mut BuildReport,
) -> Result<(), StoreError> {
    let want = sdf_params_record(&opts.sdf);
    // Decide what is missing from one snapshot.
    let todo: Vec<(String, [u8; 32])> = {
        let r = store.read()?;
        let sdfs = r.sdfs()?;
        let mut todo = Vec::new();
        for o in r.objects()? {
            let current = match sdfs.get(&o.key)? {
                Some(g) => match g.record() {
                    Ok(rec) => {
                        rec.content_hash == o.content_hash
                            && rec.params.dim == want.dim
                            && rec.params.padding == want.padding
                            && rec.params.algorithm == want.algorithm
                    }
                    Err(_) => false, // a damaged grid is recomputed
                },
                None => false,
            };
            if !current {
                todo.push((o.key, o.content_hash));
            }
        }
        todo
    };
    let total = store.read()?.object_count()? as usize;
    progress.start("sdf", todo.len() as u64);
    let batch = 2 * rayon::current_num_threads().max(1);
    let mut done = 0;
    for chunk in todo.chunks(batch) {
        let meshes = {
            let r = store.read()?;
            chunk.iter().map(|(k, _)| r.mesh(k)).collect::<Result<Vec<_>, _>>()?
        };
        let grids: Vec<Result<sdf::SdfGrid, String>> = chunk
            .par_iter()
            .zip(meshes.par_iter())
            .map(|((key, _), mesh)| match mesh {
                Some(m) => sdf::compute(m, &opts.sdf).map_err(|e| e.to_string()),
                None => Err(format!("object {key} has no mesh")),
            })
            .collect();
        for ((key, hash), grid) in chunk.iter().zip(grids) {
            match grid {
                Ok(g) => {
                    let rec = SdfRecord {
                        params: want.clone(),
                        content_hash: *hash,
                        origin: g.origin,
                        voxel_size: g.voxel_size,
                        values: g.values,
                    };
                    let mut tx = store.write()?;
                    // The object may have been removed or replaced since the snapshot.
                    if tx_object_hash(&tx, key)? == Some(*hash) {
                        tx.put_sdf(key, &rec)?;
                        tx.commit()?;
                        done += 1;
                    }
                }
                Err(error) => {
                    report.failed.push(StageFailure { key: key.clone(), stage: Stage::Sdf, error })
                }
            }
            progress.advance(1);
        }
    }
    progress.finish();
    report.stages.push((Stage::Sdf, done, total - todo.len()));
    Ok(())
}

fn tx_object_hash(
    tx: &crate::store::WriteTx<'_>,
    key: &str,
) -> Result<Option<[u8; 32]>, StoreError> {
    Ok(tx.object(key)?.map(|o| o.content_hash))
}

pub fn grasp_params_record(opts: &BuildOptions) -> GraspParamsRecord {
    GraspParamsRecord {
        sdf: sdf_params_record(&opts.sdf),
        num_grasps: opts.sampler.num_grasps as u32,
        friction: opts.sampler.friction,
        max_width: opts.gripper.max_width,
        min_distance: opts.sampler.min_distance,
        attempts_per_grasp: opts.sampler.attempts_per_grasp as u32,
        seed: opts.seed,
        algorithm: GRASP_ALGORITHM,
    }
}

/// The record of a sampled grasp set, its grasps numbered in sampling order, not yet labelled.
pub fn grasp_set_record(
    sampled: &antipodal::Sampled,
    params: GraspParamsRecord,
    content_hash: [u8; 32],
) -> GraspSetRecord {
    GraspSetRecord {
        shortfall: sampled.shortfall(params.num_grasps as usize),
        params,
        content_hash,
        attempts: sampled.attempts as u32,
        grasps: sampled
            .grasps
            .iter()
            .enumerate()
            .map(|(i, g)| GraspRecord {
                id: i as u32,
                center: g.grasp.center.coords.into(),
                axis: g.grasp.axis.into(),
                width: g.width,
                contacts: g.contacts.map(|c| c.point.coords.into()),
                normals: g.contacts.map(|c| c.normal.into()),
                moment_arms: crate::grasp::moment_arms(&g.contacts).map(Into::into),
            })
            .collect(),
        quality: None,
    }
}

fn build_grasps(
    store: &Store,
    opts: &BuildOptions,
    progress: &dyn Progress,
    report: &mut BuildReport,
) -> Result<(), StoreError> {
    let want = grasp_params_record(opts);
    // Objects whose grid is current and whose grasp set is missing or stale.
    let (todo, total) = {
        let r = store.read()?;
        let sdfs = r.sdfs()?;
        let mut todo = Vec::new();
        let objects = r.objects()?;
        for o in &objects {
            let has_grid = match sdfs.get(&o.key)? {
                Some(g) => g.record().is_ok_and(|rec| rec.content_hash == o.content_hash),
                None => false,
            };
            if !has_grid {
                continue; // the sdf stage reports why
            }
            let current = match r.grasps(&o.key) {
                Ok(Some(set)) => set.content_hash == o.content_hash && set.params == want,
                _ => false,
            };
            if !current {
                todo.push((o.key.clone(), o.content_hash));
            }
        }
        (todo, objects.len())
    };
    progress.start("grasps", todo.len() as u64);
    let batch = 2 * rayon::current_num_threads().max(1);
    let mut done = 0;
    for chunk in todo.chunks(batch) {
        let sets: Vec<Result<GraspSetRecord, String>> = {
            let r = store.read()?;
            let sdfs = r.sdfs()?;
            let meshes = chunk.iter().map(|(k, _)| r.mesh(k)).collect::<Result<Vec<_>, _>>()?;
            let guards = chunk.iter().map(|(k, _)| sdfs.get(k)).collect::<Result<Vec<_>, _>>()?;
            let grids: Vec<Result<&crate::records::v1::ArchivedSdfRecord, String>> = guards
                .iter()
                .map(|g| match g {
                    Some(g) => g.record().map_err(|e| e.to_string()),
                    None => Err("no sdf".to_string()),
                })
                .collect();
            chunk
                .par_iter()
                .zip(meshes.par_iter())
                .zip(grids.par_iter())
                .map(|(((key, hash), mesh), grid)| {
                    let mesh = mesh.as_ref().ok_or_else(|| format!("object {key} has no mesh"))?;
                    let grid = grid.as_ref().map_err(|e| e.clone())?;
                    let view = grid.view().map_err(|e| e.to_string())?;
                    let mut rng = object_rng(opts.seed, hash, "grasps", 0);
                    let sampled =
                        antipodal::sample(mesh, &view, &opts.gripper, &opts.sampler, &mut rng);
                    Ok(grasp_set_record(&sampled, want.clone(), *hash))
                })
                .collect()
        };
        for ((key, hash), set) in chunk.iter().zip(sets) {
            match set {
                Ok(set) => {
                    let mut tx = store.write()?;
                    if tx_object_hash(&tx, key)? == Some(*hash) {
                        tx.put_grasps(key, &set)?;
                        tx.commit()?;
                        done += 1;
                    }
                }
                Err(error) => report.failed.push(StageFailure {
                    key: key.clone(),
                    stage: Stage::Grasps,
                    error,
                }),
            }
            progress.advance(1);
        }
    }
    progress.finish();
    report.stages.push((Stage::Grasps, done, total - todo.len()));
    Ok(())
}

fn quality_params_record(
    opts: &BuildOptions,
    torque_scale: f64,
    torsional: f64,
) -> QualityParamsRecord {
    let u = &opts.quality.uncertainty;
    QualityParamsRecord {
        samples: opts.quality.samples as u32,
        friction: opts.sampler.friction,
        facets: opts.quality.facets as u32,
        sigma_translation: u.sigma_translation,
        sigma_rotation: u.sigma_rotation,
        sigma_friction: u.sigma_friction,
        torque_scale,
        torsional_friction: torsional,
        seed: opts.seed,
        algorithm: QUALITY_ALGORITHM,
    }
}

/// Whether stored labels were made with these options (the per-object torque scale aside).
fn quality_current(have: &QualityParamsRecord, want: &QualityParamsRecord) -> bool {
    QualityParamsRecord { torque_scale: 0.0, torsional_friction: 0.0, ..have.clone() }
        == QualityParamsRecord { torque_scale: 0.0, torsional_friction: 0.0, ..want.clone() }
}

/// Labels every grasp of one object: Z of N perturbed samples, P_F, and the unperturbed grasp's
/// closure and Ferrari-Canny epsilon. Grasps run in parallel, each on its own random stream, so
/// the result does not depend on the thread count.
pub fn label_grasps<V: ?Sized + crate::sdf::GridValues + Sync>(
    view: &crate::sdf::SdfView<'_, V>,
    set: &GraspSetRecord,
    torque_scale: f64,
    opts: &BuildOptions,
) -> QualitySetRecord {
    let wrench = WrenchParams {
        cone_facets: opts.quality.facets,
        ..WrenchParams::new(Point3::origin(), torque_scale)
    };
    let params = RobustParams {
        samples: opts.quality.samples,
        friction: opts.sampler.friction,
        uncertainty: opts.quality.uncertainty,
        wrench,
        gripper: opts.gripper,
    };
    let labels = set
        .grasps
        .par_iter()
        .map(|g| {
            let grasp =
                crate::grasp::Grasp { center: Point3::from(g.center), axis: Vector3::from(g.axis) };
            let mut rng = object_rng(opts.seed, &set.content_hash, "quality", g.id as u64);
            let (z, n) = robust::robust_closure(view, &grasp, &params, &mut rng);
            let c =
                |i: usize| Contact::new(Point3::from(g.contacts[i]), Vector3::from(g.normals[i]));
            let (closure, epsilon) =
                crate::quality::grasp_closure(&c(0), &c(1), opts.sampler.friction, &wrench)
                    .unwrap_or((false, 0.0));
            QualityRecord {
                successes: z,
                samples: n,
                pf: if n > 0 { z as f64 / n as f64 } else { 0.0 },
                epsilon,
                closure,
            }
        })
        .collect();
    QualitySetRecord {
        params: quality_params_record(
            opts,
            torque_scale,
            wrench.torsion.gamma(opts.sampler.friction),
        ),
        labels,
    }
}

/// The torque scaling length of an object: the largest distance from its centre of mass (the
/// canonical origin) to a vertex, so torques and forces are of comparable size.
pub fn torque_scale(mesh: &crate::mesh::TriMesh) -> f64 {
    mesh.vertices.iter().map(|v| v.coords.norm()).fold(0.0, f64::max).max(1e-6)
}

fn build_quality(
    store: &Store,
    opts: &BuildOptions,
    progress: &dyn Progress,
    report: &mut BuildReport,
) -> Result<(), StoreError> {
    let want = quality_params_record(opts, 0.0, 0.0);
    let (todo, total) = {
        let r = store.read()?;
        let objects = r.objects()?;
        let mut todo = Vec::new();
        for o in &objects {
            if let Ok(Some(set)) = r.grasps(&o.key) {
                let current =
                    set.quality.as_ref().is_some_and(|q| quality_current(&q.params, &want));
                if set.content_hash == o.content_hash && !current {
                    todo.push(o.key.clone());
                }
            }
        }
        (todo, objects.len())
    };
    progress.start("quality", todo.len() as u64);
    let mut done = 0;
    // Objects one at a time, grasps in parallel inside each.
    for key in &todo {
        let labelled = {
            let r = store.read()?;
            let (Some(mesh), Some(mut set)) = (r.mesh(key)?, r.grasps(key)?) else { continue };
            let sdfs = r.sdfs()?;

            match sdfs.get(key)? {
                Some(g) => match g
                    .record()
                    .map_err(|e| e.to_string())
                    .and_then(|rec| rec.view().map_err(|e| e.to_string()))
                {
                    Ok(view) => {
                        set.quality = Some(label_grasps(&view, &set, torque_scale(&mesh), opts));
                        Ok(set)
                    }
                    Err(e) => Err(e),
                },
                None => Err("no sdf".to_string()),
            }
        };
        match labelled {
            Ok(set) => {
                let mut tx = store.write()?;
                if tx_object_hash(&tx, key)? == Some(set.content_hash) {
                    tx.put_grasps(key, &set)?;
                    tx.commit()?;
                    done += 1;
                }
            }
            Err(error) => {
                report.failed.push(StageFailure { key: key.clone(), stage: Stage::Quality, error })
            }
        }
        progress.advance(1);
    }
    progress.finish();
    report.stages.push((Stage::Quality, done, total - todo.len()));
    Ok(())
}

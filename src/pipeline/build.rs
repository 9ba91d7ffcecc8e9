//! The build job: compute every missing or outdated stage of every object, in parallel, one
//! write transaction per object and stage, in key order. Killing it loses only the work in
//! flight; the next build picks up where it stopped. Output does not depend on `--jobs`.

use rayon::prelude::*;

use super::Progress;
use crate::records::v1::{SdfParamsRecord, SdfRecord};
use crate::sdf::{self, SdfParams};
use crate::store::{Store, StoreError};

/// Bump when the SDF algorithm's output changes: stored grids with another number are rebuilt.
pub const SDF_ALGORITHM: u32 = 1;

/// The stages `build` knows, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Stage {
    Sdf,
}

impl Stage {
    pub const ALL: &'static [Stage] = &[Stage::Sdf];
    pub fn name(self) -> &'static str {
        match self {
            Stage::Sdf => "sdf",
        }
    }
}

#[derive(Clone, Debug)]
pub struct BuildOptions {
    pub stages: Vec<Stage>,
    pub sdf: SdfParams,
}

impl Default for BuildOptions {
    fn default() -> Self {
        BuildOptions { stages: Stage::ALL.to_vec(), sdf: SdfParams::default() }
    }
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
}

/// Runs the requested stages on the ambient rayon pool (the caller sets `--jobs`).
pub fn run(store: &Store, opts: &BuildOptions, progress: &dyn Progress) -> Result<BuildReport, StoreError> {
    let mut report = BuildReport::default();
    for &stage in Stage::ALL.iter().filter(|s| opts.stages.contains(s)) {
        match stage {
            Stage::Sdf => build_sdf(store, opts, progress, &mut report)?,
        }
    }
    Ok(report)
}

fn sdf_params_record(p: &SdfParams) -> SdfParamsRecord {
    SdfParamsRecord { dim: p.dim, padding: p.padding, algorithm: SDF_ALGORITHM }
}

fn build_sdf(store: &Store, opts: &BuildOptions, progress: &dyn Progress, report: &mut BuildReport) -> Result<(), StoreError> {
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
                Err(error) => report.failed.push(StageFailure { key: key.clone(), stage: Stage::Sdf, error }),
            }
            progress.advance(1);
        }
    }
    progress.finish();
    report.stages.push((Stage::Sdf, done, total - todo.len()));
    Ok(())
}

fn tx_object_hash(tx: &crate::store::WriteTx<'_>, key: &str) -> Result<Option<[u8; 32]>, StoreError> {
    Ok(tx.object(key)?.map(|o| o.content_hash))
}

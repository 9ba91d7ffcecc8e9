//! The features stage: depthmap-gradient features (DESIGN 2.5) at both contacts of every stored
//! grasp, read from the object's grid, one record and one transaction per object.

use rayon::prelude::*;

use super::Progress;
use super::build::{BuildOptions, BuildReport, Stage, StageFailure};
use crate::features::{self, DepthmapParams};
use crate::math::Point3;
use crate::records::v1::{FeatureParamsRecord, FeatureSetRecord, GraspRecord};
use crate::store::{Store, StoreError};

/// Bump when the feature computation's output changes.
pub const FEATURES_ALGORITHM: u32 = 1;

pub fn params_record(p: &DepthmapParams) -> FeatureParamsRecord {
    FeatureParamsRecord {
        size: p.size as u32,
        window: p.window,
        standoff: p.standoff,
        max_depth: p.max_depth,
        sigma: p.sigma,
        orient_rays: p.orient_rays.map(|r| r as u32),
        algorithm: FEATURES_ALGORITHM,
    }
}

/// BLAKE3 over the geometry of a grasp set (ids and contacts): the features describe exactly
/// these grasps.
pub fn grasps_hash(grasps: &[GraspRecord]) -> [u8; 32] {
    let mut h = blake3::Hasher::new();
    h.update(b"dexnet grasps v1\0");
    for g in grasps {
        h.update(&g.id.to_le_bytes());
        for c in g.contacts.iter().flatten() {
            h.update(&c.to_le_bytes());
        }
    }
    h.finalize().into()
}

/// The feature record of one grasp set. Grasps run in parallel; each is a pure function of its
/// contacts and the grid, so the result does not depend on the thread count. The centre of mass
/// is the canonical origin (DESIGN 2.1).
pub fn feature_set<V: ?Sized + crate::sdf::GridValues + Sync>(
    view: &crate::sdf::SdfView<'_, V>,
    grasps: &[GraspRecord],
    content_hash: [u8; 32],
    params: &DepthmapParams,
) -> FeatureSetRecord {
    let len = features::feature_len(params.size);
    let com = Point3::origin();
    let per: Vec<Option<Vec<f32>>> = grasps
        .par_iter()
        .map(|g| {
            let a = features::contact_features(view, &Point3::from(g.contacts[0]), &com, params)
                .ok()?;
            let b = features::contact_features(view, &Point3::from(g.contacts[1]), &com, params)
                .ok()?;
            let v = features::feature_vector(&[a, b]);
            v.iter().all(|x| x.is_finite()).then_some(v)
        })
        .collect();
    let mut values = Vec::with_capacity(len * grasps.len());
    let mut valid = Vec::with_capacity(grasps.len());
    for p in per {
        match p {
            Some(v) if v.len() == len => {
                values.extend_from_slice(&v);
                valid.push(true);
            }
            _ => {
                values.extend(std::iter::repeat_n(0.0, len));
                valid.push(false);
            }
        }
    }
    FeatureSetRecord {
        params: params_record(params),
        content_hash,
        grasps_hash: grasps_hash(grasps),
        len: len as u32,
        values,
        valid,
    }
}

pub(super) fn build(
    store: &Store,
    opts: &BuildOptions,
    progress: &dyn Progress,
    report: &mut BuildReport,
) -> Result<(), StoreError> {
    let want = params_record(&opts.features);
    if let Err(e) = opts.features.validate() {
        report.errors.push((Stage::Features, e.to_string()));
        return Ok(());
    }
    let (todo, total) = {
        let r = store.read()?;
        let objects = r.objects()?;
        let mut todo = Vec::new();
        for o in &objects {
            let Ok(Some(set)) = r.grasps(&o.key) else { continue };
            if set.content_hash != o.content_hash {
                continue; // the grasps stage reports why
            }
            let current = match r.features(&o.key) {
                Ok(Some(f)) => {
                    f.content_hash == o.content_hash
                        && f.params == want
                        && f.grasps_hash == grasps_hash(&set.grasps)
                }
                _ => false,
            };
            if !current {
                todo.push(o.key.clone());
            }
        }
        (todo, objects.len())
    };
    progress.start("features", todo.len() as u64);
    let mut done = 0;
    for key in &todo {
        let computed = {
            let r = store.read()?;
            let Some(set) = r.grasps(key)? else { continue };
            let sdfs = r.sdfs()?;
            match sdfs.get(key)? {
                Some(g) => g
                    .record()
                    .map_err(|e| e.to_string())
                    .and_then(|rec| rec.view().map_err(|e| e.to_string()))
                    .map(|view| feature_set(&view, &set.grasps, set.content_hash, &opts.features)),
                None => Err("no sdf".to_string()),
            }
        };
        match computed {
            Ok(rec) => {
                let mut tx = store.write()?;
                if tx.object(key)?.map(|o| o.content_hash) == Some(rec.content_hash) {
                    tx.put_features(key, &rec)?;
                    tx.commit()?;
                    done += 1;
                }
            }
            Err(error) => {
                report.failed.push(StageFailure { key: key.clone(), stage: Stage::Features, error })
            }
        }
        progress.advance(1);
    }
    progress.finish();
    report.stages.push((Stage::Features, done, total - todo.len()));
    Ok(())
}

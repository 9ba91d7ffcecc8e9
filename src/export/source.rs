//! Reading what an export writes, from one consistent snapshot: the live dataset or a named
//! release (whose frozen blobs never change), filtered by key pattern and minimum P_F.

use super::{ExportGrasp, ExportObject, ExportSdf};
use crate::keys::glob_match;
use crate::records::{self, v1, v2};
use crate::store::{MAX_MESH_BYTES, ObjectBytes, ReadTx, StoreError};

/// Which objects and grasps to export.
#[derive(Clone, Debug, Default)]
pub struct Selection {
    /// Export this release instead of the live dataset.
    pub release: Option<String>,
    /// Keep objects whose key matches this glob (`*` any run of characters, `?` one).
    pub pattern: Option<String>,
    /// Keep grasps with P_F at least this (grasps without labels are dropped when set).
    pub min_pf: Option<f64>,
    /// Include SDF grids.
    pub with_sdf: bool,
    /// Leave the meshes out (an empty mesh in each object): for the tables (csv, npz), which
    /// write none, so a large export does not decode every mesh.
    pub skip_mesh: bool,
}

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SourceError {
    #[error("no release {0:?}; `dexnet release list` lists them")]
    NoRelease(String),
    #[error(
        "release {0} was made without grids; make one with `dexnet release create NAME --with-sdf`"
    )]
    NoGrids(String),
    #[error(transparent)]
    Store(#[from] StoreError),
}

/// The objects to export, in key order.
pub fn load(r: &ReadTx, sel: &Selection) -> Result<Vec<ExportObject>, SourceError> {
    let mut out = Vec::new();
    for_each(r, sel, |o| {
        out.push(o);
        Ok::<(), SourceError>(())
    })?;
    Ok(out)
}

/// Hands each object to export to `f`, in key order, reading and decoding one at a time, so a
/// writer that streams (csv, npz) holds one object's records and grid at once, not the dataset.
pub fn for_each<E: From<SourceError>>(
    r: &ReadTx,
    sel: &Selection,
    mut f: impl FnMut(ExportObject) -> Result<(), E>,
) -> Result<(), E> {
    match &sel.release {
        Some(name) => {
            let rel = r
                .release(name)
                .map_err(SourceError::from)?
                .ok_or_else(|| SourceError::NoRelease(name.clone()))?;
            if sel.with_sdf && !rel.with_sdf {
                return Err(SourceError::NoGrids(name.clone()).into());
            }
            for e in rel
                .objects
                .iter()
                .filter(|e| sel.pattern.as_deref().is_none_or(|p| glob_match(p, &e.key)))
            {
                let b = r.release_object(&rel, e).map_err(SourceError::from)?;
                f(convert(b, sel)?)?;
            }
        }
        None => {
            for o in r.objects().map_err(SourceError::from)? {
                if sel.pattern.as_deref().is_none_or(|p| glob_match(p, &o.key))
                    && let Some(b) = r.object_bytes(&o.key).map_err(SourceError::from)?
                {
                    f(convert(b, sel)?)?;
                }
            }
        }
    }
    Ok(())
}

fn corrupt(table: &'static str, key: &str, e: impl ToString) -> StoreError {
    StoreError::Corrupt { table, key: key.to_string(), reason: e.to_string() }
}

fn convert(b: ObjectBytes, sel: &Selection) -> Result<ExportObject, SourceError> {
    let key = b.record.key.clone();
    let mesh = if sel.skip_mesh {
        crate::mesh::TriMesh::new(Vec::new(), Vec::new())
    } else {
        v1::MeshRecord::decode(&b.mesh, MAX_MESH_BYTES)
            .and_then(v1::MeshRecord::into_mesh)
            .map_err(|e| corrupt("meshes", &key, e))?
    };
    let mut grasps = Vec::new();
    let approaches: Option<v2::ApproachSetRecord> = match &b.approaches {
        Some(bytes) => {
            Some(records::from_bytes(bytes).map_err(|e| corrupt("approaches", &key, e))?)
        }
        None => None,
    };
    if let Some(bytes) = &b.grasps {
        let set: v1::GraspSetRecord =
            records::from_bytes(bytes).map_err(|e| corrupt("grasps", &key, e))?;
        // Approaches describe this grasp set only if computed from the same grasps (hashed
        // once per object, not per grasp).
        let current = approaches.as_ref().filter(|a| {
            a.approaches.len() == set.grasps.len()
                && a.grasps_hash == v2::approach_grasps_hash(&set.grasps)
        });
        for (i, g) in set.grasps.iter().enumerate() {
            let q = set.quality.as_ref().and_then(|q| q.labels.get(i));
            let ap = current.map(|a| (&a.params, &a.approaches[i]));
            if let Some(min) = sel.min_pf
                && q.is_none_or(|q| q.pf < min)
            {
                continue;
            }
            grasps.push(ExportGrasp {
                id: g.id,
                center: g.center,
                axis: g.axis,
                width: g.width,
                contacts: g.contacts,
                normals: g.normals,
                pf: q.map(|q| q.pf),
                successes: q.map(|q| q.successes),
                samples: q.map(|q| q.samples),
                epsilon: q.map(|q| q.epsilon),
                approach: ap.map(|(p, a)| {
                    let axis = crate::math::Vector3::from(g.axis);
                    let center = crate::math::Vector3::from(g.center);
                    super::ExportApproach {
                        direction: a.best.map(|b| {
                            crate::gripper::approach::approach_at(&center, &axis, b, p.angles)
                                .into()
                        }),
                        free_angles: a.free.count_ones(),
                        angles: p.angles,
                        fits: a.fits,
                        real_hand: p.samples > 0,
                        tcp: p.tcp,
                        hand_pf: (a.hand_samples > 0)
                            .then(|| a.hand_successes as f64 / a.hand_samples as f64),
                    }
                }),
            });
        }
    }
    let sdf = match (&b.sdf, sel.with_sdf) {
        (Some(bytes), true) => {
            let (_, _, grid) = bytes.decode(&key)?;
            Some(ExportSdf {
                dim: grid.dim,
                origin: grid.origin,
                voxel_size: grid.voxel_size,
                values: grid.values,
            })
        }
        _ => None,
    };
    // The hand the exported approaches were searched for, when it is a real one and its
    // approaches describe these grasps.
    let gripper = approaches.as_ref().filter(|a| a.params.samples > 0).and_then(|a| {
        grasps.iter().any(|g| g.approach.is_some()).then(|| super::ExportGripper {
            name: a.params.gripper.clone(),
            opening: a.params.opening,
            tcp: a.params.tcp,
        })
    });
    Ok(ExportObject {
        key,
        gripper,
        dataset: b.record.dataset,
        category: b.record.category,
        mesh,
        obj_from_file: b.record.obj_from_file,
        scale: b.record.scale,
        grasps,
        sdf,
        embedding: None,
    })
}

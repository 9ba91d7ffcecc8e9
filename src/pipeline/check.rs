//! `check`: validate every record and every cross-reference between tables, collecting problems
//! instead of stopping at the first.

use std::collections::BTreeSet;

use crate::store::{ReadTx, SCHEMA_VERSION, StoreError};

/// The outcome of a check.
#[derive(Debug, Default)]
pub struct CheckReport {
    pub objects: u64,
    pub problems: Vec<String>,
}

impl CheckReport {
    pub fn ok(&self) -> bool {
        self.problems.is_empty()
    }
}

/// Checks one snapshot. Only failures to read the database at all are an `Err`.
pub fn run(r: &ReadTx) -> Result<CheckReport, StoreError> {
    let mut rep = CheckReport::default();
    let meta = r.meta()?;
    if meta.schema_version != SCHEMA_VERSION {
        rep.problems.push(format!("schema version is {}, expected {SCHEMA_VERSION}", meta.schema_version));
    }
    let objects = r.objects_checked()?;
    rep.objects = objects.len() as u64;
    let mesh_keys: BTreeSet<String> = r.mesh_keys()?.into_iter().collect();
    let mut object_keys = BTreeSet::new();
    for (key, rec) in objects {
        object_keys.insert(key.clone());
        let rec = match rec {
            Ok(rec) => rec,
            Err(e) => {
                rep.problems.push(e.to_string());
                continue;
            }
        };
        if rec.generation > meta.generation {
            rep.problems.push(format!(
                "object {key} was written in generation {} but the database is at generation {}",
                rec.generation, meta.generation
            ));
        }
        match r.mesh(&key) {
            Ok(Some(mesh)) => {
                if mesh.vertices.len() as u64 != rec.stats.vertices || mesh.faces.len() as u64 != rec.stats.faces {
                    rep.problems.push(format!(
                        "object {key}: its mesh has {} vertices and {} faces but the record says {} and {}",
                        mesh.vertices.len(),
                        mesh.faces.len(),
                        rec.stats.vertices,
                        rec.stats.faces
                    ));
                }
            }
            Ok(None) => rep.problems.push(format!("object {key} has no mesh")),
            Err(e) => rep.problems.push(e.to_string()),
        }
    }
    for k in mesh_keys.difference(&object_keys) {
        rep.problems.push(format!("mesh {k} belongs to no object"));
    }
    let sdfs = r.sdfs()?;
    for key in sdfs.keys()? {
        let Some(guard) = sdfs.get(&key)? else { continue };
        match (guard.record(), r.object(&key)) {
            (Err(e), _) => rep.problems.push(e.to_string()),
            (Ok(_), Ok(None)) => rep.problems.push(format!("sdf {key} belongs to no object")),
            (Ok(g), Ok(Some(o))) if g.content_hash != o.content_hash => {
                rep.problems.push(format!("sdf {key} was computed from another version of the object"))
            }
            (Ok(g), _) if g.values.iter().any(|v| !v.to_native().is_finite()) => {
                rep.problems.push(format!("sdf {key} holds a value that is not finite"))
            }
            _ => {}
        }
    }
    for key in r.grasp_keys()? {
        let set = match r.grasps(&key) {
            Ok(Some(set)) => set,
            Ok(None) => continue,
            Err(e) => {
                rep.problems.push(e.to_string());
                continue;
            }
        };
        match r.object(&key) {
            Ok(None) => rep.problems.push(format!("grasps {key} belong to no object")),
            Ok(Some(o)) if o.content_hash != set.content_hash => {
                rep.problems.push(format!("grasps {key} were sampled from another version of the object"))
            }
            _ => {}
        }
        if set.grasps.iter().enumerate().any(|(i, g)| g.id as usize != i) {
            rep.problems.push(format!("grasps {key}: ids are not 0..{}", set.grasps.len()));
        }
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if set.grasps.iter().any(|g| !finite(&g.center) || !finite(&g.axis) || !(g.width.is_finite())) {
            rep.problems.push(format!("grasps {key}: a grasp holds a value that is not finite"));
        }
        if let Some(q) = &set.quality {
            if q.labels.len() != set.grasps.len() {
                rep.problems.push(format!(
                    "grasps {key}: {} quality labels for {} grasps",
                    q.labels.len(),
                    set.grasps.len()
                ));
            }
            if q.labels.iter().any(|l| l.successes > l.samples || (l.pf - l.successes as f64 / l.samples.max(1) as f64).abs() > 1e-12) {
                rep.problems.push(format!("grasps {key}: a label's P_F does not equal successes / samples"));
            }
        }
    }
    for rel in r.releases()? {
        for e in &rel.objects {
            if let Err(err) = r.release_object(e) {
                rep.problems.push(format!("release {}: object {}: {err}", rel.name, e.key));
            }
        }
    }
    Ok(rep)
}

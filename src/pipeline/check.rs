//! `check`: validate every record and every cross-reference between tables, collecting problems
//! instead of stopping at the first.

use std::collections::BTreeSet;

use super::build::BUILD_PARAMS_KEY;
use super::stages::STAGES;
use crate::store::{ReadTx, SCHEMA_VERSION, StoreError};

/// The outcome of a check.
#[derive(Debug, Default)]
pub struct CheckReport {
    pub objects: u64,
    pub problems: Vec<String>,
    /// Per stage, records a build with the recorded parameters would recompute (not damage).
    pub stale: Vec<(&'static str, usize)>,
    /// The file's schema version when it is not this build's: not damage, and nothing else was
    /// checked (`migrate` upgrades an older file).
    pub other_schema: Option<u32>,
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
        // The tables below are read with this version's record types, which another version's
        // tables do not match: the version is the one problem to report (a migration that ran
        // out of disk leaves the old version whole).
        let fix = if meta.schema_version < SCHEMA_VERSION {
            "run `dexnet migrate` to upgrade it"
        } else {
            "use a newer dexnet"
        };
        rep.problems.push(format!(
            "schema version is {}, expected {SCHEMA_VERSION}: {fix}",
            meta.schema_version
        ));
        rep.other_schema = Some(meta.schema_version);
        return Ok(rep);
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
                if mesh.vertices.len() as u64 != rec.stats.vertices
                    || mesh.faces.len() as u64 != rec.stats.faces
                {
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
    // Every stage's records against the objects and the database's recorded build parameters,
    // from the stage registry (`Stage::stored`, `Stage::params`).
    let declared: Option<serde_json::Value> =
        r.meta_str(BUILD_PARAMS_KEY)?.and_then(|s| serde_json::from_str(&s).ok());
    for stage in STAGES {
        let c = stage.cross_check(r, declared.as_ref().and_then(|d| d.get(stage.name())))?;
        rep.problems.extend(c.problems);
        if c.stale > 0 {
            rep.stale.push((stage.name(), c.stale));
        }
    }
    // The summaries `ls` and `stats` read agree with the records they summarise.
    for o in r.objects()? {
        let want = r.summary_from_records(&o.key);
        match (r.summary_record(&o.key), want) {
            (Ok(Some(have)), Ok(want)) if have == want => {}
            (Ok(Some(have)), Ok(want)) => rep.problems.push(format!(
                "summary of {} says stages {:?} and {} grasps; its records say {:?} and {}",
                o.key,
                have.stage_names(),
                have.grasps,
                want.stage_names(),
                want.grasps
            )),
            (Ok(None), _) => rep.problems.push(format!("object {} has no summary", o.key)),
            (Err(e), _) | (_, Err(e)) => rep.problems.push(e.to_string()),
        }
    }
    // What the records hold, table by table (damaged records were reported above).
    let sdfs = r.sdfs()?;
    for key in sdfs.keys()? {
        let Some(guard) = sdfs.get(&key)? else { continue };
        // Validation of the header was reported above; this decodes the values.
        if guard.record().is_ok()
            && let Err(e) = guard.grid()
        {
            rep.problems.push(e.to_string());
        }
    }
    for key in r.grasp_keys()? {
        let Ok(Some(set)) = r.grasps(&key) else { continue };
        if set.grasps.iter().enumerate().any(|(i, g)| g.id as usize != i) {
            rep.problems.push(format!("grasps {key}: ids are not 0..{}", set.grasps.len()));
        }
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if set
            .grasps
            .iter()
            .any(|g| !finite(&g.center) || !finite(&g.axis) || !(g.width.is_finite()))
        {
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
            if q.labels.iter().any(|l| {
                l.successes > l.samples
                    || (l.pf - l.successes as f64 / l.samples.max(1) as f64).abs() > 1e-12
            }) {
                rep.problems.push(format!(
                    "grasps {key}: a label's P_F does not equal successes / samples"
                ));
            }
        }
    }
    check_features(r, &mut rep)?;
    check_similarity(r, &mut rep)?;
    for rel in r.releases()? {
        for e in &rel.objects {
            if let Err(err) = r.release_object(&rel, e) {
                rep.problems.push(format!("release {}: object {}: {err}", rel.name, e.key));
            }
        }
    }
    // A damaged record shared by two stages (grasps and their labels) is reported once.
    let mut seen = BTreeSet::new();
    rep.problems.retain(|p| seen.insert(p.clone()));
    Ok(rep)
}

fn check_features(r: &ReadTx, rep: &mut CheckReport) -> Result<(), StoreError> {
    for key in r.feature_keys()? {
        let Ok(Some(f)) = r.features(&key) else { continue };
        if f.values.iter().any(|v| !v.is_finite()) {
            rep.problems.push(format!("features {key} hold a value that is not finite"));
        }
    }
    Ok(())
}

/// Embeddings' values, and the similarity index against the embeddings: every
/// indexed vector is its object's stored embedding, bit for bit, under the index's PCA, and every
/// embedding projected with that PCA is indexed.
fn check_similarity(r: &ReadTx, rep: &mut CheckReport) -> Result<(), StoreError> {
    let sim = match r.similarity() {
        Ok(s) => s,
        Err(e) => {
            rep.problems.push(e.to_string());
            None
        }
    };
    let mut projected = BTreeSet::new();
    for (key, e) in r.embeddings()? {
        let Ok(e) = e else { continue };
        if e.pooled.iter().chain(&e.embedding).any(|v| !v.is_finite()) {
            rep.problems.push(format!("embedding {key} holds a value that is not finite"));
        }
        if e.pca_id.is_some() && e.embedding.len() != crate::embed::EMBED_DIM {
            rep.problems.push(format!(
                "embedding {key} has {} values, not {}",
                e.embedding.len(),
                crate::embed::EMBED_DIM
            ));
        }
        if let Some(s) = &sim
            && e.pca_id.as_deref() == Some(s.pca_id.as_str())
            && e.model_id == s.model_id
        {
            projected.insert(key);
        }
    }
    let Some(s) = sim else { return Ok(()) };
    let pca = match crate::embed::pca::Pca::from_bytes(&s.pca) {
        Ok(p) => p,
        Err(e) => {
            rep.problems.push(format!("similarity index: its PCA does not load: {e}"));
            return Ok(());
        }
    };
    if pca.id() != s.pca_id {
        rep.problems
            .push("similarity index: its PCA does not match the id it is stored under".into());
    }
    let index = match crate::embed::hnsw::Index::from_bytes(&s.hnsw) {
        Ok(i) => i,
        Err(e) => {
            rep.problems.push(format!("similarity index: its HNSW graph does not load: {e}"));
            return Ok(());
        }
    };
    if index.len() != s.keys.len() {
        rep.problems.push(format!(
            "similarity index: {} graph items for {} keys",
            index.len(),
            s.keys.len()
        ));
    }
    let mut indexed = BTreeSet::new();
    for (i, key) in s.keys.iter().enumerate() {
        if !indexed.insert(key.clone()) {
            rep.problems.push(format!("similarity index: {key} is indexed twice"));
            continue;
        }
        let stored = r.embedding(key).ok().flatten();
        match (index.vector(i as u64), stored) {
            (None, _) => rep
                .problems
                .push(format!("similarity index: item {i} ({key}) is missing from the graph")),
            (_, None) => rep.problems.push(format!(
                "similarity index: {key} has no embedding (removed since? run `dexnet build`)"
            )),
            (Some(v), Some(e)) => {
                if e.pca_id.as_deref() != Some(s.pca_id.as_str()) || v != e.embedding.as_slice() {
                    rep.problems.push(format!(
                        "similarity index: {key}'s vector differs from its stored embedding"
                    ));
                }
            }
        }
    }
    for key in projected.difference(&indexed) {
        rep.problems.push(format!("similarity index: embedding {key} is not in the index"));
    }
    Ok(())
}

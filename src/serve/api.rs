//! The JSON and binary answers under `/api/` (the README lists them): each reads one snapshot
//! through [`crate::pipeline::snapshot`] and the pipeline's jobs (`similar`, `plan`, `stats`), the
//! same ones the command line and the Python package call. Nothing here writes the database.

use std::sync::{Arc, Mutex, PoisonError};

use serde_json::{Value, json};

use super::http::{BadRequest, Reply, Target};
use super::payload::Payload;
use super::{Viewer, status_of};
use crate::gripper::HandModel;
use crate::pipeline::plan::{self, PlanRequest};
use crate::pipeline::similar::{self, Query};
use crate::pipeline::snapshot::{Snapshot, SnapshotError};
use crate::planner::Policy;

/// Caps on what one request may ask for (documented in the README).
pub const MAX_LIMIT: u64 = 1000;
pub const MAX_K: u64 = 50;
pub const MAX_ITERATIONS: u64 = 20_000;
pub const MAX_NEIGHBORS: u64 = 50;
pub const MAX_THUMBNAIL: u64 = 512;

/// One row of the dataset table.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Row {
    pub key: String,
    pub dataset: String,
    pub category: Option<String>,
    pub stages: Vec<&'static str>,
    pub grasps: Option<usize>,
    pub best_pf: Option<f64>,
}

/// The dataset table of the last generation read, so that paging and sorting 10,000 objects
/// reads the summaries once per change of the database, not once per request.
#[derive(Default)]
pub struct RowCache {
    inner: Mutex<Option<(u64, Arc<Vec<Row>>)>>,
}

impl RowCache {
    fn rows(&self, s: &Snapshot) -> Result<Arc<Vec<Row>>, SnapshotError> {
        let generation = s.read_tx().meta()?.generation;
        if let Some((g, rows)) = &*self.inner.lock().unwrap_or_else(PoisonError::into_inner)
            && *g == generation
        {
            return Ok(rows.clone());
        }
        let rows = self.rows_uncached(s)?;
        let rows = Arc::new(rows);
        *self.inner.lock().unwrap_or_else(PoisonError::into_inner) =
            Some((generation, rows.clone()));
        Ok(rows)
    }
}

/// An error of a pipeline job as an answer.
fn fail(e: &(dyn std::error::Error + 'static), status: u16) -> Reply {
    Reply::error(status, crate::pipeline::sentence(e))
}

fn snapshot_fail(e: &SnapshotError) -> Reply {
    let status = match e {
        SnapshotError::Store(s) => status_of(s),
        SnapshotError::Source(crate::export::source::SourceError::Store(s)) => status_of(s),
        _ => 404,
    };
    fail(e, status)
}

impl From<BadRequest> for Reply {
    fn from(b: BadRequest) -> Reply {
        Reply::error(400, b.0)
    }
}

impl From<SnapshotError> for Reply {
    fn from(e: SnapshotError) -> Reply {
        snapshot_fail(&e)
    }
}

/// `/api/stats`: `dexnet stats --json`, computed once per generation of the file (it reads
/// every summary: 0.1 to 0.5 s at 5,000 objects).
pub fn stats(v: &Viewer, s: &Snapshot) -> Result<Reply, Reply> {
    let generation = s.read_tx().meta().map_err(|e| fail(&e, status_of(&e)))?.generation;
    let cached = v.stats.lock().unwrap_or_else(PoisonError::into_inner).clone();
    let mut doc = match cached {
        Some((g, doc)) if g == generation => doc,
        _ => {
            let st = crate::pipeline::stats::stats(s.read_tx(), false)
                .map_err(|e| fail(&e, status_of(&e)))?;
            let bytes = std::fs::metadata(v.lease.path()).map(|m| m.len()).unwrap_or(0);
            let doc = st.document(bytes);
            *v.stats.lock().unwrap_or_else(PoisonError::into_inner) =
                Some((generation, doc.clone()));
            doc
        }
    };
    doc["db"] = json!(v.opts.shown);
    doc["release"] = json!(s.release_name());
    Ok(Reply::json(&doc))
}

/// `/api/objects?offset&limit&sort&order&q&dataset&category&stage`: one page of the table.
pub fn objects(v: &Viewer, s: &Snapshot, t: &Target) -> Result<Reply, Reply> {
    let offset = t.int("offset", 0, 0, u64::from(u32::MAX))? as usize;
    let limit = t.int("limit", 100, 1, MAX_LIMIT)? as usize;
    let sort = match t.text("sort")? {
        "" => "key",
        s @ ("key" | "dataset" | "category" | "stages" | "grasps" | "best_pf") => s,
        other => return Err(Reply::error(400, format!("cannot sort by {other:?}"))),
    };
    let desc = match t.text("order")? {
        "" | "asc" => false,
        "desc" => true,
        other => {
            return Err(Reply::error(400, format!("order must be asc or desc, not {other:?}")));
        }
    };
    let q = t.text("q")?.to_lowercase();
    let (dataset, category, stage) = (t.text("dataset")?, t.text("category")?, t.text("stage")?);
    let rows = if s.release_name().is_some() {
        Arc::new(v.rows.rows_uncached(s)?)
    } else {
        v.rows.rows(s)?
    };
    let mut datasets: Vec<&str> = rows.iter().map(|r| r.dataset.as_str()).collect();
    datasets.sort_unstable();
    datasets.dedup();
    let mut categories: Vec<&str> = rows.iter().filter_map(|r| r.category.as_deref()).collect();
    categories.sort_unstable();
    categories.dedup();
    let mut kept: Vec<&Row> = rows
        .iter()
        .filter(|r| q.is_empty() || r.key.to_lowercase().contains(&q))
        .filter(|r| dataset.is_empty() || r.dataset == dataset)
        .filter(|r| category.is_empty() || r.category.as_deref() == Some(category))
        .filter(|r| stage.is_empty() || r.stages.contains(&stage))
        .collect();
    let none_last = |a: Option<f64>, b: Option<f64>| match (a, b) {
        (Some(a), Some(b)) => a.total_cmp(&b),
        (Some(_), None) => std::cmp::Ordering::Less,
        (None, Some(_)) => std::cmp::Ordering::Greater,
        (None, None) => std::cmp::Ordering::Equal,
    };
    kept.sort_by(|a, b| {
        let o = match sort {
            "dataset" => a.dataset.cmp(&b.dataset),
            "category" => a.category.cmp(&b.category),
            "stages" => a.stages.len().cmp(&b.stages.len()),
            "grasps" => a.grasps.cmp(&b.grasps),
            "best_pf" => none_last(a.best_pf, b.best_pf),
            _ => std::cmp::Ordering::Equal,
        };
        let o = if desc { o.reverse() } else { o };
        o.then_with(|| a.key.cmp(&b.key))
    });
    if desc && sort == "key" {
        kept.reverse();
    }
    let page: Vec<&Row> = kept.iter().skip(offset).take(limit).copied().collect();
    Ok(Reply::json(&json!({
        "total": rows.len(),
        "matching": kept.len(),
        "offset": offset,
        "limit": limit,
        "objects": page,
        "datasets": datasets,
        "categories": categories,
    })))
}

impl RowCache {
    fn rows_uncached(&self, s: &Snapshot) -> Result<Vec<Row>, SnapshotError> {
        Ok(s.objects(None)?
            .into_iter()
            .map(|r| Row {
                key: r.record.key,
                dataset: r.record.dataset,
                category: r.record.category,
                stages: r.stages,
                grasps: r.grasps,
                best_pf: r.best_pf,
            })
            .collect())
    }
}

/// The hand the approach stage used for `key`, when its geometry is known (a shipped
/// description with the stored fingerprint): boxes in the canonical hand frame, fingers open.
fn hand_of(s: &Snapshot, key: &str) -> Option<Value> {
    if s.release_name().is_some() {
        return None;
    }
    let ap = s.read_tx().approaches(key).ok()??;
    let p = &ap.params;
    let model = HandModel::shipped(&p.gripper).ok()?;
    let known = blake3::Hash::from(model.hash()).to_hex().to_string() == p.gripper_hash;
    let boxes: Vec<Value> = if known {
        model
            .boxes(p.opening)
            .iter()
            .map(
                |b| json!({"min": [b.min.x, b.min.y, b.min.z], "max": [b.max.x, b.max.y, b.max.z]}),
            )
            .collect()
    } else {
        Vec::new()
    };
    Some(json!({
        "name": p.gripper,
        "opening": p.opening,
        "tcp": p.tcp,
        "angles": p.angles,
        "geometry_known": known,
        "boxes": boxes,
    }))
}

/// `/api/object?key`: the object document (`show --json` less the grasp list), plus the hand.
pub fn object(s: &Snapshot, key: &str) -> Result<Reply, Reply> {
    let mut doc = s.document(key)?;
    doc["gripper"] = hand_of(s, key).unwrap_or(Value::Null);
    doc["release"] = json!(s.release_name());
    Ok(Reply::json(&doc))
}

/// `/api/mesh?key`: vertices `f32 (V, 3)` and faces `u32 (F, 3)`, canonical frame, metres.
pub fn mesh(s: &Snapshot, key: &str) -> Result<Reply, Reply> {
    let m = s.mesh(key)?;
    let mut p = Payload::default();
    p.push(
        "vertices",
        &[m.vertices.len(), 3],
        m.vertices.iter().flat_map(|v| [v.x as f32, v.y as f32, v.z as f32]),
    );
    p.push("faces", &[m.faces.len(), 3], m.faces.iter().flatten().copied());
    Ok(Reply::bytes("application/octet-stream", p.finish(json!({"key": key}))))
}

/// `/api/grasps?key`: every grasp as columns (see the README), with the hand when known.
pub fn grasps(s: &Snapshot, key: &str) -> Result<Reply, Reply> {
    let c = s.grasps(key)?;
    let n = c.n;
    let f = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
    let mut p = Payload::default();
    p.push("id", &[n], c.id.iter().map(|&i| i as u32));
    p.push("center", &[n, 3], f(&c.center));
    p.push("axis", &[n, 3], f(&c.axis));
    p.push("width", &[n], f(&c.width));
    p.push("contacts", &[n, 2, 3], f(&c.contacts));
    p.push("pf", &[n], f(&c.pf));
    p.push("successes", &[n], c.successes.iter().map(|&x| x as i32));
    p.push("samples", &[n], c.samples.iter().map(|&x| x as i32));
    p.push("epsilon", &[n], f(&c.epsilon));
    if let Some(a) = &c.approach {
        p.push("approach_free", &[n], a.free.iter().map(|&b| b.count_ones()));
        p.push("approach_best", &[n], a.best.iter().map(|&b| b as i32));
        p.push("approach_direction", &[n, 3], f(&a.direction));
        p.push("approach_clearance", &[n], a.clearance.iter().copied());
        p.push("fits", &[n], a.fits.iter().map(|&b| u8::from(b)));
        p.push("hand_pf", &[n], f(&a.hand_pf));
    }
    let meta = json!({
        "key": key,
        "n": n,
        "approach_angles": c.approach_angles,
        "gripper": hand_of(s, key),
    });
    Ok(Reply::bytes("application/octet-stream", p.finish(meta)))
}

/// `/api/sdf?key&axis=0|1|2&index`: one slice of the grid, `f32 (dim, dim)`; for axis 0 the
/// rows are j and the columns k (the README's `[i][j][k]`), for 1 rows i, columns k, for 2 rows
/// i, columns j. Distances in metres.
pub fn sdf(s: &Snapshot, t: &Target, key: &str) -> Result<Reply, Reply> {
    let axis = t.int("axis", 2, 0, 2)? as usize;
    let g = s.sdf(key)?;
    let d = g.dim;
    let index = t.int("index", (d / 2) as u64, 0, d.saturating_sub(1) as u64)? as usize;
    let at = |i: usize, j: usize, k: usize| {
        g.values.get((i * d + j) * d + k).copied().unwrap_or(f32::NAN)
    };
    let mut slice = Vec::with_capacity(d * d);
    for a in 0..d {
        for b in 0..d {
            slice.push(match axis {
                0 => at(index, a, b),
                1 => at(a, index, b),
                _ => at(a, b, index),
            });
        }
    }
    let mut p = Payload::default();
    p.push("values", &[d, d], slice);
    let meta = json!({
        "key": key, "dim": d, "axis": axis, "index": index,
        "origin": g.origin, "voxel_size": g.voxel_size,
    });
    Ok(Reply::bytes("application/octet-stream", p.finish(meta)))
}

/// `/api/similar?key&k`: `dexnet similar KEY --json`.
pub fn similar(s: &Snapshot, t: &Target, key: &str) -> Result<Reply, Reply> {
    let k = t.int("k", 8, 1, MAX_K)? as usize;
    s.live_only("similar")?;
    let res = similar::similar(s.read_tx(), &s.shown, Query::Key(key), k).map_err(|e| {
        let status = match &e {
            similar::EmbedFileError::Query(similar::QueryError::Store(st))
            | similar::EmbedFileError::Store(st) => status_of(st),
            similar::EmbedFileError::Query(similar::QueryError::Damaged { .. }) => 500,
            _ => 404,
        };
        fail(&e, status)
    })?;
    Ok(Reply::json(&res.document()))
}

/// `/api/plan?key&policy&iterations&seed&neighbors`: `dexnet plan KEY --json` with the
/// convergence curve, the 10 best grasps.
pub fn plan(s: &Snapshot, t: &Target, key: &str) -> Result<Reply, Reply> {
    let policy: Policy = match t.text("policy")? {
        "" => Policy::Dexnet,
        p => p.parse().map_err(|e: crate::planner::PlanError| Reply::error(400, e.to_string()))?,
    };
    let req = PlanRequest {
        policy,
        iterations: t.int("iterations", 2000, 1, MAX_ITERATIONS)? as usize,
        neighbors: t.int("neighbors", 10, 1, MAX_NEIGHBORS)? as usize,
        seed: t.int("seed", 0, 0, u64::from(u32::MAX))?,
        bandwidths: None,
        grasps: crate::grasp::antipodal::SamplerParams::default().num_grasps,
    };
    s.live_only("plan")?;
    let res = plan::plan(s.read_tx(), &s.shown, plan::Target::Key(key), &req).map_err(|e| {
        let status = match &e {
            plan::PlanSetupError::Store(st) => status_of(st),
            plan::PlanSetupError::Plan(_) => 400,
            plan::PlanSetupError::Bandwidths(_) | plan::PlanSetupError::BadSdf { .. } => 500,
            _ => 404,
        };
        fail(&e, status)
    })?;
    Ok(Reply::json(&plan::document(&res, 10)))
}

/// `/api/thumbnail?key&size`: a PNG of the object (and its five best grasps), `viz`'s picture.
pub fn thumbnail(s: &Snapshot, t: &Target, key: &str) -> Result<Reply, Reply> {
    let size = t.int("size", 160, 16, MAX_THUMBNAIL)? as u32;
    let m = s.mesh(key)?;
    let marks = match s.grasps(key) {
        Ok(c) => {
            let mut idx: Vec<usize> = (0..c.n).filter(|&i| c.pf[i].is_finite()).collect();
            idx.sort_by(|&a, &b| c.pf[b].total_cmp(&c.pf[a]).then(a.cmp(&b)));
            idx.iter()
                .take(5)
                .map(|&i| {
                    let p = |j: usize| {
                        [
                            c.contacts[6 * i + 3 * j],
                            c.contacts[6 * i + 3 * j + 1],
                            c.contacts[6 * i + 3 * j + 2],
                        ]
                    };
                    crate::viz::picture::GraspMark::from_contacts(p(0), p(1), c.pf[i])
                })
                .collect()
        }
        Err(_) => Vec::new(),
    };
    let vertices: Vec<[f64; 3]> = m.vertices.iter().map(|v| [v.x, v.y, v.z]).collect();
    let opts = crate::viz::picture::PictureOptions {
        width: size,
        height: size,
        legend: false,
        score_range: Some((0.0, 1.0)),
        ..Default::default()
    };
    let png = crate::viz::picture::render_picture(&vertices, &m.faces, &marks, &opts)
        .map_err(|e| fail(&e, 500))?;
    Ok(Reply::bytes("image/png", png))
}

/// Files of `--experiment DIR` the page may show: plots and tables, directly in the folder.
fn experiment_files(dir: &std::path::Path) -> Vec<(String, u64)> {
    let Ok(rd) = std::fs::read_dir(dir) else { return Vec::new() };
    let mut out: Vec<(String, u64)> = rd
        .filter_map(Result::ok)
        .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
        .filter_map(|e| {
            let name = e.file_name().into_string().ok()?;
            let ext = name.rsplit_once('.')?.1;
            let shown = matches!(ext, "svg" | "png" | "csv" | "json" | "md" | "txt");
            (shown && !name.starts_with('.')).then(|| (name, e.metadata().map_or(0, |m| m.len())))
        })
        .collect();
    out.sort();
    out
}

/// `/api/experiment`: the experiment folder's plots and tables.
pub fn experiment(v: &Viewer) -> Reply {
    match &v.opts.experiment {
        None => Reply::error(404, "no experiment folder: start `dexnet serve --experiment DIR`"),
        Some(dir) => {
            let files: Vec<Value> = experiment_files(dir)
                .into_iter()
                .map(|(name, bytes)| json!({"name": name, "bytes": bytes}))
                .collect();
            Reply::json(&json!({"dir": dir.display().to_string(), "files": files}))
        }
    }
}

/// `/api/experiment/file?name`: one of those files, by exact name.
pub fn experiment_file(v: &Viewer, t: &Target) -> Result<Reply, Reply> {
    let Some(dir) = &v.opts.experiment else {
        return Err(Reply::error(
            404,
            "no experiment folder: start `dexnet serve --experiment DIR`",
        ));
    };
    let name = t.text("name")?;
    if !experiment_files(dir).iter().any(|(n, _)| n == name) {
        return Err(Reply::error(404, format!("no file {name:?} in the experiment folder")));
    }
    let body = std::fs::read(dir.join(name))
        .map_err(|e| Reply::error(500, format!("cannot read {name}: {e}")))?;
    let ct = match name.rsplit_once('.').map_or("", |x| x.1) {
        "svg" => "image/svg+xml",
        "png" => "image/png",
        "json" => "application/json",
        _ => "text/plain; charset=utf-8",
    };
    Ok(Reply::bytes(ct, body))
}

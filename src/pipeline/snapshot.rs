//! What a front end reads from one snapshot, as plain Rust columns: the Python package turns
//! them into numpy arrays without another copy, the web viewer (`serve`) into typed-array
//! payloads. A snapshot is one read transaction over the live dataset or one named release
//! (whose frozen blobs hold the objects, meshes, grasps and, when frozen with them, grids).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use std::sync::Arc;

use crate::export::source::SourceError;
use crate::keys::glob_match;
use crate::mesh::TriMesh;
use crate::records::{self, v1, v2};
use crate::store::{Access, MAX_MESH_BYTES, ReadTx, SdfBytes, Store, StoreError};

/// Why a snapshot read failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SnapshotError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error(transparent)]
    Source(#[from] SourceError),
    /// The data is not built yet, or the release does not freeze it.
    #[error("{0}")]
    Missing(String),
}

/// A named release and where each of its objects sits in it.
struct Release {
    record: v2::ReleaseRecord,
    index: HashMap<String, usize>,
}

/// One open read transaction (and the file handle under it).
pub struct Snapshot {
    /// The path as the caller gave it, for messages (the command line's `--db` as typed).
    pub shown: String,
    r: ReadTx,
    release: Option<Release>,
    // Dropped after the transaction (fields drop in declaration order).
    _store: Arc<Store>,
}

/// One object's row of `objects()`.
pub struct ObjectRow {
    pub record: v1::ObjectRecord,
    pub stages: Vec<&'static str>,
    pub grasps: Option<usize>,
    pub best_pf: Option<f64>,
}

/// A grid, `[i][j][k]` with k fastest.
pub struct Grid {
    pub dim: usize,
    pub values: Vec<f32>,
    pub origin: [f64; 3],
    pub voxel_size: f64,
    pub padding: Option<u32>,
}

/// Approach columns, one entry per grasp.
#[derive(Default)]
pub struct ApproachCols {
    pub free: Vec<u64>,
    pub best: Vec<i64>,
    pub direction: Vec<f64>,
    pub clearance: Vec<f32>,
    pub fits: Vec<bool>,
    pub hand_pf: Vec<f64>,
}

/// Grasp columns, one entry per grasp (of one object, or of many concatenated).
#[derive(Default)]
pub struct GraspCols {
    pub n: usize,
    pub object_index: Vec<i64>,
    pub id: Vec<i64>,
    pub center: Vec<f64>,
    pub axis: Vec<f64>,
    pub width: Vec<f64>,
    pub contacts: Vec<f64>,
    pub normals: Vec<f64>,
    pub pf: Vec<f64>,
    pub successes: Vec<i64>,
    pub samples: Vec<i64>,
    pub epsilon: Vec<f64>,
    pub closure: Vec<bool>,
    /// Present when some object's approaches describe its grasps.
    pub approach: Option<ApproachCols>,
    /// Approach angles per turn about the axis, when every object with approaches agrees.
    pub approach_angles: Option<u32>,
    /// Objects with approaches disagree on the number of angles.
    angles_differ: bool,
}

/// Depthmap-gradient features of one object's grasps.
pub struct Features {
    pub n: usize,
    pub len: usize,
    pub values: Vec<f32>,
    pub valid: Vec<bool>,
}

fn missing(msg: String) -> SnapshotError {
    SnapshotError::Missing(msg)
}

impl Snapshot {
    /// Opens `path` read-only and begins one read transaction; with `release`, reads that
    /// release's frozen contents instead of the live dataset.
    pub fn open(
        path: &Path,
        shown: &str,
        release: Option<&str>,
    ) -> Result<Snapshot, SnapshotError> {
        Self::begin(Arc::new(Store::open(path, Access::Read)?), shown, release)
    }

    /// Begins one read transaction on an open store (shared by concurrent readers, as the web
    /// viewer's requests share one).
    pub fn begin(
        store: Arc<Store>,
        shown: &str,
        release: Option<&str>,
    ) -> Result<Snapshot, SnapshotError> {
        let r = store.read()?;
        let release = match release {
            None => None,
            Some(name) => {
                let record =
                    r.release(name)?.ok_or_else(|| SourceError::NoRelease(name.to_string()))?;
                let index =
                    record.objects.iter().enumerate().map(|(i, e)| (e.key.clone(), i)).collect();
                Some(Release { record, index })
            }
        };
        Ok(Snapshot { shown: shown.to_string(), r, release, _store: store })
    }

    pub fn read_tx(&self) -> &ReadTx {
        &self.r
    }

    pub fn release_name(&self) -> Option<&str> {
        self.release.as_ref().map(|r| r.record.name.as_str())
    }

    fn path_buf(&self) -> PathBuf {
        PathBuf::from(&self.shown)
    }

    /// The error for a key this snapshot lacks, with the store's "did you mean".
    fn no_object(&self, key: &str) -> SnapshotError {
        match &self.release {
            None => match self.r.no_object(key) {
                Ok(e) | Err(e) => e.into(),
            },
            Some(rel) => {
                let hint =
                    crate::keys::suggestion(key, rel.record.objects.iter().map(|e| e.key.as_str()));
                StoreError::NoObject { key: key.to_string(), path: self.path_buf(), hint }.into()
            }
        }
    }

    fn entry(&self, key: &str) -> Result<Option<&v1::ReleaseEntry>, SnapshotError> {
        match &self.release {
            None => Ok(None),
            Some(rel) => match rel.index.get(key) {
                Some(&i) => Ok(Some(&rel.record.objects[i])),
                None => Err(self.no_object(key)),
            },
        }
    }

    /// What a release does not freeze.
    fn not_frozen(&self, what: &str) -> SnapshotError {
        missing(format!(
            "release {} freezes objects, meshes, grasps and grids, not {what}; read the live dataset for it",
            self.release_name().unwrap_or_default()
        ))
    }

    fn blob(&self, hash: &[u8; 32]) -> Result<Vec<u8>, SnapshotError> {
        Ok(self.r.blob(hash)?)
    }

    /// Every key, in order, optionally those matching a glob.
    pub fn keys(&self, pattern: Option<&str>) -> Result<Vec<String>, SnapshotError> {
        let keep = |k: &str| pattern.is_none_or(|p| glob_match(p, k));
        Ok(match &self.release {
            Some(rel) => {
                rel.record.objects.iter().filter(|e| keep(&e.key)).map(|e| e.key.clone()).collect()
            }
            None => self.r.objects()?.into_iter().map(|o| o.key).filter(|k| keep(k)).collect(),
        })
    }

    /// Whether this snapshot has an object `key`.
    pub fn contains(&self, key: &str) -> Result<bool, SnapshotError> {
        Ok(match &self.release {
            Some(rel) => rel.index.contains_key(key),
            None => self.r.object(key)?.is_some(),
        })
    }

    /// The object record of `key`.
    pub fn record(&self, key: &str) -> Result<v1::ObjectRecord, SnapshotError> {
        match self.entry(key)? {
            Some(e) => {
                let bytes = self.blob(&e.object)?;
                let rec: v1::ObjectRecord =
                    records::from_bytes(&bytes).map_err(|err| StoreError::Corrupt {
                        table: "blobs",
                        key: key.to_string(),
                        reason: err.to_string(),
                    })?;
                Ok(rec)
            }
            None => match self.r.object(key)? {
                Some(o) => Ok(o),
                None => Err(self.no_object(key)),
            },
        }
    }

    /// `objects()`: each object's record and summary.
    pub fn objects(&self, pattern: Option<&str>) -> Result<Vec<ObjectRow>, SnapshotError> {
        let mut out = Vec::new();
        for key in self.keys(pattern)? {
            out.push(self.row(&key)?);
        }
        Ok(out)
    }

    /// One object's record and summary.
    pub fn row(&self, key: &str) -> Result<ObjectRow, SnapshotError> {
        let record = self.record(key)?;
        match self.entry(key)? {
            None => {
                let s = self.r.summary(key)?;
                Ok(ObjectRow { record, stages: s.stages, grasps: s.grasps, best_pf: s.best_pf })
            }
            Some(e) => {
                let mut stages = vec!["mesh"];
                if e.sdf.is_some() {
                    stages.push("sdf");
                }
                let set = self.grasp_set(key)?;
                if set.is_some() {
                    stages.push("grasps");
                }
                let labelled = set.as_ref().and_then(|s| s.quality.as_ref());
                if labelled.is_some() {
                    stages.push("quality");
                }
                let best_pf = labelled.and_then(|q| q.labels.iter().map(|l| l.pf).reduce(f64::max));
                Ok(ObjectRow { record, stages, grasps: set.map(|s| s.grasps.len()), best_pf })
            }
        }
    }

    /// The preprocessed mesh.
    pub fn mesh(&self, key: &str) -> Result<TriMesh, SnapshotError> {
        match self.entry(key)? {
            Some(e) => {
                let bytes = self.blob(&e.mesh)?;
                v1::MeshRecord::decode(&bytes, MAX_MESH_BYTES)
                    .and_then(v1::MeshRecord::into_mesh)
                    .map_err(|err| StoreError::Corrupt {
                        table: "meshes",
                        key: key.to_string(),
                        reason: err.to_string(),
                    })
                    .map_err(SnapshotError::from)
            }
            None => match self.r.mesh(key)? {
                Some(m) => Ok(m),
                None => {
                    self.record(key)?;
                    Err(missing(format!("object {key} has no mesh")))
                }
            },
        }
    }

    /// The signed distance grid.
    pub fn sdf(&self, key: &str) -> Result<Grid, SnapshotError> {
        let no_grid = || missing(format!("object {key} has no sdf yet: run `dexnet build`"));
        let (params, grid) = match self.entry(key)? {
            Some(e) => {
                let rel = self.release.as_ref().map(|r| &r.record);
                let Some(h) = &e.sdf else {
                    return Err(match rel {
                        Some(r) if !r.with_sdf => SourceError::NoGrids(r.name.clone()).into(),
                        _ => no_grid(),
                    });
                };
                let layout = rel.map_or(2, |r| r.sdf_layout);
                let bytes = SdfBytes { layout, bytes: self.blob(h)? };
                let (params, _, grid) = bytes.decode(key)?;
                (Some(params), grid)
            }
            None => {
                let sdfs = self.r.sdfs()?;
                let Some(g) = sdfs.get(key)? else {
                    self.record(key)?;
                    return Err(no_grid());
                };
                let padding = g.record()?.params.padding.to_native();
                let grid = g.grid()?;
                return Ok(Grid {
                    dim: grid.dim as usize,
                    values: grid.values,
                    origin: grid.origin,
                    voxel_size: grid.voxel_size,
                    padding: Some(padding),
                });
            }
        };
        Ok(Grid {
            dim: grid.dim as usize,
            values: grid.values,
            origin: grid.origin,
            voxel_size: grid.voxel_size,
            padding: params.map(|p| p.padding),
        })
    }

    /// The stored grasp set (`None`: no grasps yet).
    pub fn grasp_set(&self, key: &str) -> Result<Option<v1::GraspSetRecord>, SnapshotError> {
        match self.entry(key)? {
            Some(e) => match &e.grasps {
                None => Ok(None),
                Some(h) => {
                    let bytes = self.blob(h)?;
                    records::from_bytes(&bytes)
                        .map(Some)
                        .map_err(|err| StoreError::Corrupt {
                            table: "grasps",
                            key: key.to_string(),
                            reason: err.to_string(),
                        })
                        .map_err(SnapshotError::from)
                }
            },
            None => Ok(self.r.grasps(key)?),
        }
    }

    /// The approaches that describe `set` (same grasps), if stored.
    fn approaches_for(
        &self,
        key: &str,
        set: &v1::GraspSetRecord,
    ) -> Result<Option<v2::ApproachSetRecord>, SnapshotError> {
        if self.release.is_some() {
            return Ok(None);
        }
        Ok(self.r.approaches(key)?.filter(|a| {
            a.approaches.len() == set.grasps.len()
                && a.grasps_hash == v2::approach_grasps_hash(&set.grasps)
        }))
    }

    /// One object's grasps as columns.
    pub fn grasps(&self, key: &str) -> Result<GraspCols, SnapshotError> {
        let Some(set) = self.grasp_set(key)? else {
            self.record(key)?;
            return Err(missing(format!("object {key} has no grasps yet: run `dexnet build`")));
        };
        let ap = self.approaches_for(key, &set)?;
        let mut cols = GraspCols::default();
        cols.push(0, &set, ap.as_ref());
        Ok(cols)
    }

    /// All grasps of the objects matching `pattern`, concatenated in key order, with each
    /// grasp's row in the returned key list. Objects without grasps are listed and contribute
    /// none.
    pub fn all_grasps(
        &self,
        pattern: Option<&str>,
    ) -> Result<(Vec<String>, GraspCols), SnapshotError> {
        let keys = self.keys(pattern)?;
        let mut cols = GraspCols::default();
        for (i, key) in keys.iter().enumerate() {
            if let Some(set) = self.grasp_set(key)? {
                let ap = self.approaches_for(key, &set)?;
                cols.push(i as i64, &set, ap.as_ref());
            }
        }
        Ok((keys, cols))
    }

    /// The depthmap-gradient features of every grasp.
    pub fn features(&self, key: &str) -> Result<Features, SnapshotError> {
        if self.entry(key)?.is_some() {
            return Err(self.not_frozen("features"));
        }
        let Some(f) = self.r.features(key)? else {
            self.record(key)?;
            return Err(missing(format!("object {key} has no features yet: run `dexnet build`")));
        };
        Ok(Features { n: f.valid.len(), len: f.len as usize, values: f.values, valid: f.valid })
    }

    /// The shape embedding (`pooled`: the CNN's pooled features before the PCA instead).
    pub fn embedding(&self, key: &str, pooled: bool) -> Result<Vec<f32>, SnapshotError> {
        if self.entry(key)?.is_some() {
            return Err(self.not_frozen("embeddings"));
        }
        let none = || missing(format!("object {key} has no embedding yet: run `dexnet build`"));
        let Some(e) = self.r.embedding(key)? else {
            self.record(key)?;
            return Err(none());
        };
        let v = if pooled { e.pooled } else { e.embedding };
        if v.is_empty() {
            return Err(none());
        }
        Ok(v)
    }

    /// Refuses jobs that read live-only data (the similarity index, features) on a release.
    pub fn live_only(&self, what: &str) -> Result<(), SnapshotError> {
        match self.release {
            Some(_) => Err(missing(format!(
                "{what} reads the live dataset's index and features, which release {} does not freeze; open the database without a release",
                self.release_name().unwrap_or_default()
            ))),
            None => Ok(()),
        }
    }
}

impl GraspCols {
    /// Appends one object's grasp set (row `object` of the key list).
    fn push(&mut self, object: i64, set: &v1::GraspSetRecord, ap: Option<&v2::ApproachSetRecord>) {
        let n = set.grasps.len();
        let start = self.n;
        for (i, g) in set.grasps.iter().enumerate() {
            let q = set.quality.as_ref().and_then(|q| q.labels.get(i));
            self.object_index.push(object);
            self.id.push(i64::from(g.id));
            self.center.extend_from_slice(&g.center);
            self.axis.extend_from_slice(&g.axis);
            self.width.push(g.width);
            for c in &g.contacts {
                self.contacts.extend_from_slice(c);
            }
            for c in &g.normals {
                self.normals.extend_from_slice(c);
            }
            self.pf.push(q.map_or(f64::NAN, |q| q.pf));
            self.successes.push(q.map_or(-1, |q| i64::from(q.successes)));
            self.samples.push(q.map_or(-1, |q| i64::from(q.samples)));
            self.epsilon.push(q.map_or(f64::NAN, |q| q.epsilon));
            self.closure.push(q.is_some_and(|q| q.closure));
        }
        self.n += n;
        if let Some(ap) = ap {
            let angles = ap.params.angles;
            match self.approach_angles {
                None if !self.angles_differ => self.approach_angles = Some(angles),
                Some(a) if a != angles => {
                    self.approach_angles = None;
                    self.angles_differ = true;
                }
                _ => {}
            }
        }
        if ap.is_none() && self.approach.is_none() {
            return;
        }
        let cols = self.approach.get_or_insert_with(|| ApproachCols::missing(start));
        match ap {
            Some(ap) => {
                for (g, a) in set.grasps.iter().zip(&ap.approaches) {
                    cols.free.push(a.free);
                    cols.best.push(a.best.map_or(-1, i64::from));
                    let dir = a.best.map(|b| {
                        let c = crate::math::Vector3::from(g.center);
                        let x = crate::math::Vector3::from(g.axis);
                        crate::gripper::approach::approach_at(&c, &x, b, ap.params.angles)
                    });
                    match dir {
                        Some(d) => cols.direction.extend_from_slice(&[d.x, d.y, d.z]),
                        None => cols.direction.extend_from_slice(&[f64::NAN; 3]),
                    }
                    cols.clearance.push(a.clearance);
                    cols.fits.push(a.fits);
                    cols.hand_pf.push(if a.hand_samples > 0 {
                        f64::from(a.hand_successes) / f64::from(a.hand_samples)
                    } else {
                        f64::NAN
                    });
                }
            }
            None => cols.extend_missing(n),
        }
    }
}

impl ApproachCols {
    /// Columns for `n` grasps without approaches.
    fn missing(n: usize) -> ApproachCols {
        let mut c = ApproachCols::default();
        c.extend_missing(n);
        c
    }

    fn extend_missing(&mut self, n: usize) {
        self.free.extend(std::iter::repeat_n(0, n));
        self.best.extend(std::iter::repeat_n(-1, n));
        self.direction.extend(std::iter::repeat_n(f64::NAN, 3 * n));
        self.clearance.extend(std::iter::repeat_n(f32::NAN, n));
        self.fits.extend(std::iter::repeat_n(false, n));
        self.hand_pf.extend(std::iter::repeat_n(f64::NAN, n));
    }
}

impl Snapshot {
    /// One object's document: `dexnet show KEY --json` less the ranked grasp list (the grasp
    /// columns give every grasp), as the Python package's `info` and the viewer's
    /// `/api/object` return it.
    pub fn document(&self, key: &str) -> Result<serde_json::Value, SnapshotError> {
        use serde_json::json;
        let vec3 = |v: &[f64; 3]| json!([v[0], v[1], v[2]]);
        let row = self.row(key)?;
        let o = &row.record;
        let st = &o.stats;
        let live_grid = match (row.stages.contains(&"sdf"), &self.release) {
            (true, None) => {
                // The record's header: no need to decode the grid for its shape.
                let sdfs = self.r.sdfs()?;
                match sdfs.get(key)? {
                    Some(g) => {
                        let rec = g.record()?;
                        Some(json!({
                            "dim": rec.params.dim.to_native(),
                            "padding": rec.params.padding.to_native(),
                            "voxel_size": rec.voxel_size.to_native(),
                            "origin": rec.origin.iter().map(|c| c.to_native()).collect::<Vec<_>>(),
                        }))
                    }
                    None => None,
                }
            }
            _ => None,
        };
        let sdf = if live_grid.is_some() {
            live_grid
        } else if row.stages.contains(&"sdf") {
            let g = self.sdf(key)?;
            Some(json!({
                "dim": g.dim,
                "padding": g.padding,
                "voxel_size": g.voxel_size,
                "origin": g.origin.to_vec(),
            }))
        } else {
            None
        };
        let set = self.grasp_set(key)?;
        // Approaches count only while they describe these very grasps (as `show` says).
        let approaches = match &set {
            Some(set) => self.approaches_for(key, set)?,
            None => None,
        };
        Ok(json!({
            "gripper": approaches.as_ref().map(|a| a.params.gripper.clone()),
            "approach_angles": approaches.as_ref().map(|a| a.params.angles),
            "key": o.key,
            "dataset": o.dataset,
            "category": o.category,
            "split": o.split,
            "scanned": o.scanned,
            "source": o.source_path,
            "format": o.source_format,
            "content_hash": o.content_hash.iter().map(|b| format!("{b:02x}")).collect::<String>(),
            "generation": o.generation,
            "vertices": st.vertices,
            "faces": st.faces,
            "watertight": st.watertight,
            "stages": row.stages,
            "bbox": {"min": vec3(&st.bbox_min), "max": vec3(&st.bbox_max)},
            "area": st.area,
            "volume": st.volume,
            "scale": o.scale,
            "obj_from_file": o.obj_from_file.chunks(4).map(|r| r.to_vec()).collect::<Vec<_>>(),
            "sdf": sdf,
            "num_grasps": set.as_ref().map_or(0, |s| s.grasps.len()),
            "grasp_shortfall": set.as_ref().and_then(|s| s.shortfall.clone()),
            "best_pf": row.best_pf,
            "preprocessing": {
                "source_vertices": st.source_vertices,
                "source_faces": st.source_faces,
                "degenerate_faces": st.degenerate_faces,
                "merged_vertices": st.merged_vertices,
                "unreferenced_vertices": st.unreferenced_vertices,
                "flipped_orientation": st.flipped_orientation,
            },
        }))
    }
}

//! Schema version 2 records: what changed from version 1, and the unchanged records re-exported.
//! Frozen like `v1`; `schema/v2.md` describes these bytes and `migrations/0001-v1-to-v2.md` the
//! step from version 1.
//!
//! New in version 2: SDF grids and depthmap features are stored compactly (`sdf::compact`,
//! `features::compact`; about 20x and 4x smaller), a per-object summary answers `ls` and `stats`
//! without reading the big records, and a release says which layout its frozen grids have.
//! A type name carries the schema version that introduced its layout (`dexnet.Sdf.v2`); tables
//! whose records did not change keep their `v1` names.

use rkyv::{Archive, Deserialize, Serialize};

use super::RecordError;
use crate::sdf::SdfGrid;

pub use super::v1::{
    EMBEDDING_TYPE, EmbeddingRecord, FeatureParamsRecord, GRASPS_TYPE, GraspParamsRecord,
    GraspRecord, GraspSetRecord, MESH_TYPE, MODEL_TYPE, MeshRecord, MeshStats, ModelRecord,
    OBJECT_TYPE, ObjectRecord, QualityParamsRecord, QualityRecord, QualitySetRecord, ReleaseEntry,
    SIMILARITY_TYPE, SdfParamsRecord, SimilarityIndexRecord,
};

pub const SDF_TYPE: &str = "dexnet.Sdf.v2";
pub const FEATURES_TYPE: &str = "dexnet.FeatureSet.v2";
pub const SUMMARY_TYPE: &str = "dexnet.Summary.v2";
pub const RELEASE_TYPE: &str = "dexnet.Release.v2";
pub const APPROACHES_TYPE: &str = "dexnet.ApproachSet.v2";

/// `encoding` of an [`SdfRecord`]: `sdf::compact` (the only one so far).
pub const SDF_COMPACT: u32 = 1;
/// `encoding` of a [`FeatureSetRecord`]: `features::compact` (the only one so far).
pub const FEATURES_COMPACT: u32 = 1;
/// Most feature values one record may decode to (100,000 grasps of 13 x 13 features; a build
/// keeps 250 per object by default).
pub const MAX_FEATURE_VALUES: usize = 100_000 * 676;

/// A signed distance grid, compactly encoded (`sdf::compact`): within 4 voxels of the surface
/// each value is within 1/128 voxel of the computed f32, farther out within 1/4 voxel. Readers
/// decode the whole grid ([`ArchivedSdfRecord::decode`], about 2-4 ms for 100^3) and query the
/// f32 copy; the header fields are read in place without decoding.
#[derive(Archive, Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct SdfRecord {
    pub params: SdfParamsRecord,
    /// The object's content hash when the grid was computed.
    pub content_hash: [u8; 32],
    pub origin: [f64; 3],
    pub voxel_size: f64,
    /// How `values` is encoded: [`SDF_COMPACT`].
    pub encoding: u32,
    /// `sdf::compact::encode_grid` of the `dim^3` values (`[i][j][k]`, `k` fastest).
    pub values: Vec<u8>,
}

impl SdfRecord {
    /// Encodes a computed grid.
    pub fn from_grid(params: SdfParamsRecord, content_hash: [u8; 32], grid: &SdfGrid) -> Self {
        SdfRecord {
            params,
            content_hash,
            origin: grid.origin,
            voxel_size: grid.voxel_size,
            encoding: SDF_COMPACT,
            values: crate::sdf::compact::encode_grid(&grid.values, grid.dim, grid.voxel_size),
        }
    }
}

impl ArchivedSdfRecord {
    /// Validates stored bytes in place: bytecheck, then what it cannot see (a known encoding,
    /// `dim` in range, a positive finite voxel size and a finite origin). The values are checked
    /// when decoded.
    pub fn access(bytes: &[u8]) -> Result<&ArchivedSdfRecord, RecordError> {
        let rec: &ArchivedSdfRecord = super::access(bytes)?;
        let dim = rec.params.dim.to_native();
        if !(2..=crate::sdf::MAX_DIM).contains(&dim) {
            return Err(RecordError::Inconsistent(format!("grid dimension {dim} is out of range")));
        }
        if rec.encoding.to_native() != SDF_COMPACT {
            return Err(RecordError::Inconsistent(format!(
                "unknown grid encoding {}",
                rec.encoding.to_native()
            )));
        }
        if !(rec.voxel_size.to_native() > 0.0 && rec.voxel_size.to_native().is_finite())
            || rec.origin.iter().any(|c| !c.to_native().is_finite())
        {
            return Err(RecordError::Inconsistent(
                "voxel size or origin is not a positive finite number".into(),
            ));
        }
        Ok(rec)
    }

    pub fn params(&self) -> SdfParamsRecord {
        SdfParamsRecord {
            dim: self.params.dim.to_native(),
            padding: self.params.padding.to_native(),
            algorithm: self.params.algorithm.to_native(),
        }
    }

    /// The full f32 grid.
    pub fn decode(&self) -> Result<SdfGrid, RecordError> {
        let dim = self.params.dim.to_native();
        let voxel_size = self.voxel_size.to_native();
        let values = crate::sdf::compact::decode_grid(self.values.as_slice(), dim, voxel_size)
            .map_err(|e| RecordError::Inconsistent(e.to_string()))?;
        Ok(SdfGrid { dim, origin: self.origin.map(|c| c.to_native()), voxel_size, values })
    }
}

/// Depthmap-gradient features of every grasp of one object, compactly encoded
/// (`features::compact`: multiples of 1/1024, so within 1/2048 of the computed f32). Decoded
/// into the in-memory form, which has the fields of `v1::FeatureSetRecord`.
#[derive(Archive, Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct FeatureSetRecord {
    pub params: FeatureParamsRecord,
    pub content_hash: [u8; 32],
    pub grasps_hash: [u8; 32],
    /// Values per grasp: `4 size^2`.
    pub len: u32,
    /// Per grasp: false when its features could not be computed (the values are then zero).
    pub valid: Vec<bool>,
    /// How `values` is encoded: [`FEATURES_COMPACT`].
    pub encoding: u32,
    /// `features::compact::encode` of the `grasps x len` values, grasp-major.
    pub values: Vec<u8>,
}

impl FeatureSetRecord {
    pub fn encode(f: &super::v1::FeatureSetRecord) -> Self {
        FeatureSetRecord {
            params: f.params.clone(),
            content_hash: f.content_hash,
            grasps_hash: f.grasps_hash,
            len: f.len,
            valid: f.valid.clone(),
            encoding: FEATURES_COMPACT,
            values: crate::features::compact::encode(&f.values),
        }
    }

    /// The in-memory form, checked: a known encoding and `len` values per grasp.
    pub fn decode(self) -> Result<super::v1::FeatureSetRecord, RecordError> {
        if self.encoding != FEATURES_COMPACT {
            return Err(RecordError::Inconsistent(format!(
                "unknown feature encoding {}",
                self.encoding
            )));
        }
        let n = (self.len as usize).checked_mul(self.valid.len()).ok_or_else(|| {
            RecordError::Inconsistent(format!("{} grasps of {} values", self.valid.len(), self.len))
        })?;
        // Memory is bounded by this cap, not by what a damaged record claims.
        if n > MAX_FEATURE_VALUES {
            return Err(RecordError::Inconsistent(format!(
                "{n} feature values exceed the {MAX_FEATURE_VALUES} a record may hold"
            )));
        }
        let values = crate::features::compact::decode(&self.values, n)
            .map_err(|e| RecordError::Inconsistent(e.to_string()))?;
        Ok(super::v1::FeatureSetRecord {
            params: self.params,
            content_hash: self.content_hash,
            grasps_hash: self.grasps_hash,
            len: self.len,
            values,
            valid: self.valid,
        })
    }
}

/// What `ls` and `stats` show of one object, kept by the store in the same transaction as every
/// record it summarises (so `ls` reads a few hundred bytes per object, not the grids): which
/// stages have a record, and the grasp counts and P_F values. `check` recomputes it.
#[derive(Archive, Serialize, Deserialize, Debug, Clone, PartialEq, Default)]
pub struct SummaryRecord {
    /// Bit `i` set: stage [`SUMMARY_STAGES`]`[i]` has a stored record.
    pub stages: u32,
    /// Grasps in the grasp set (0 without one).
    pub grasps: u32,
    /// P_F of every labelled grasp, in grasp order (empty until the quality stage ran).
    pub pf: Vec<f64>,
    /// Bytes of each stage's stored record, by the stage's bit (`quality` and `index` are 0:
    /// their data lies inside the `grasps` and `embedding` records), so `stats` sums table
    /// sizes without reading them.
    pub bytes: [u64; 8],
}

/// The stage bits of [`SummaryRecord::stages`]. Frozen: new stages take the next bit.
pub const SUMMARY_STAGES: [&str; 8] =
    ["mesh", "sdf", "grasps", "quality", "features", "embedding", "index", "approaches"];

/// The order [`SummaryRecord::stage_names`] lists stages in (the build's).
const PIPELINE_ORDER: [&str; 8] =
    ["mesh", "sdf", "grasps", "quality", "approaches", "features", "embedding", "index"];

impl SummaryRecord {
    pub fn bit(stage: &str) -> u32 {
        SUMMARY_STAGES.iter().position(|s| *s == stage).map_or(0, |i| 1 << i)
    }

    pub fn has(&self, stage: &str) -> bool {
        self.stages & Self::bit(stage) != 0
    }

    pub fn set(&mut self, stage: &str, on: bool) {
        if on {
            self.stages |= Self::bit(stage);
        } else {
            self.stages &= !Self::bit(stage);
            self.set_bytes(stage, 0);
        }
    }

    /// Records that `stage`'s stored record takes `n` bytes.
    pub fn set_bytes(&mut self, stage: &str, n: usize) {
        if let Some(i) = SUMMARY_STAGES.iter().position(|s| *s == stage) {
            self.bytes[i] = n as u64;
        }
    }

    /// The bytes recorded for `stage`'s record.
    pub fn bytes_of(&self, stage: &str) -> u64 {
        SUMMARY_STAGES.iter().position(|s| *s == stage).map_or(0, |i| self.bytes[i])
    }

    /// Presence and size of `stage`'s record at once.
    pub fn set_record(&mut self, stage: &str, bytes: Option<usize>) {
        self.set(stage, bytes.is_some());
        self.set_bytes(stage, bytes.unwrap_or(0));
    }

    /// Stage names with a record, in pipeline order.
    pub fn stage_names(&self) -> Vec<&'static str> {
        PIPELINE_ORDER.iter().copied().filter(|s| self.has(s)).collect()
    }

    /// Sets the grasp fields from a grasp set (or clears them).
    pub fn set_grasps(&mut self, set: Option<&GraspSetRecord>) {
        self.set("grasps", set.is_some());
        self.set("quality", set.is_some_and(|s| s.quality.is_some()));
        self.grasps = set.map_or(0, |s| s.grasps.len() as u32);
        self.pf = set
            .and_then(|s| s.quality.as_ref())
            .map(|q| q.labels.iter().map(|l| l.pf).collect())
            .unwrap_or_default();
    }
}

/// A release (as `v1::ReleaseRecord`), plus the layout of the grid records it froze: releases
/// taken under schema 1 keep their `dexnet.Sdf.v1` bytes through the migration, so their
/// exports stay byte-identical.
#[derive(Archive, Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct ReleaseRecord {
    pub name: String,
    pub note: Option<String>,
    pub generation: u64,
    pub tool_version: String,
    pub created_unix: u64,
    pub with_sdf: bool,
    pub objects: Vec<ReleaseEntry>,
    pub digest: [u8; 32],
    /// Schema version of the frozen grid records' layout: 1 (`dexnet.Sdf.v1`) or 2.
    pub sdf_layout: u32,
}

impl ReleaseRecord {
    /// A release frozen under schema 1, as the migration carries it over.
    pub fn from_v1(r: super::v1::ReleaseRecord) -> Self {
        ReleaseRecord {
            name: r.name,
            note: r.note,
            generation: r.generation,
            tool_version: r.tool_version,
            created_unix: r.created_unix,
            with_sdf: r.with_sdf,
            objects: r.objects,
            digest: r.digest,
            sdf_layout: 1,
        }
    }
}

/// Decodes grid record bytes of either layout into the grid and its provenance.
pub fn decode_sdf_bytes(
    bytes: &[u8],
    layout: u32,
) -> Result<(SdfParamsRecord, [u8; 32], SdfGrid), RecordError> {
    match layout {
        1 => {
            let rec: super::v1::SdfRecord = super::from_bytes(bytes)?;
            let dim = rec.params.dim;
            if dim < 2 || (dim as usize).checked_pow(3) != Some(rec.values.len()) {
                return Err(RecordError::Inconsistent(format!(
                    "{} values for a {dim}^3 grid",
                    rec.values.len()
                )));
            }
            let grid =
                SdfGrid { dim, origin: rec.origin, voxel_size: rec.voxel_size, values: rec.values };
            Ok((rec.params, rec.content_hash, grid))
        }
        2 => {
            let rec = ArchivedSdfRecord::access(bytes)?;
            Ok((rec.params(), rec.content_hash, rec.decode()?))
        }
        other => Err(RecordError::Inconsistent(format!("unknown grid layout {other}"))),
    }
}

/// The collision-free approaches of every grasp of one object for one gripper (the approach
/// stage, `gripper::approach`), in grasp order. New in schema 2: a file without the
/// `approaches` table (one migrated from schema 1) has no approaches yet.
#[derive(Archive, Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct ApproachSetRecord {
    pub params: ApproachParamsRecord,
    /// The object's content hash when computed.
    pub content_hash: [u8; 32],
    /// BLAKE3 over the grasps' ids, centres, axes and widths ([`approach_grasps_hash`]).
    pub grasps_hash: [u8; 32],
    /// One per grasp, in the grasp set's order.
    pub approaches: Vec<ApproachRecord>,
}

/// BLAKE3 over what the approaches of a grasp set depend on: ids, centres, axes and widths.
pub fn approach_grasps_hash(grasps: &[GraspRecord]) -> [u8; 32] {
    let mut h = blake3::Hasher::new();
    h.update(b"dexnet approach grasps v1\0");
    // The same bytes as one update per field, gathered per grasp (BLAKE3's cost is per call).
    let mut buf = Vec::with_capacity(60);
    for g in grasps {
        buf.clear();
        buf.extend_from_slice(&g.id.to_le_bytes());
        for x in g.center.iter().chain(&g.axis).chain(std::iter::once(&g.width)) {
            buf.extend_from_slice(&x.to_le_bytes());
        }
        h.update(&buf);
    }
    h.finalize().into()
}

/// What an approach set was computed with.
#[derive(Archive, Serialize, Deserialize, Debug, Clone, PartialEq, serde::Serialize)]
pub struct ApproachParamsRecord {
    /// The description's `name`.
    pub gripper: String,
    /// `HandModel::hash` of the description, hex.
    pub gripper_hash: String,
    /// The opening the fingers approach with, metres.
    pub opening: f64,
    /// The fingertip centre in the canonical hand frame (+z the approach), metres.
    pub tcp: [f64; 3],
    /// Approach angles searched around the closing axis (at most 64).
    pub angles: u32,
    pub margin: f64,
    pub standoff: f64,
    /// N of the hand-aware P_F (0: not computed, the ideal jaws); the noise and friction are
    /// the quality stage's.
    pub samples: u32,
    pub friction: f64,
    pub facets: u32,
    pub sigma_translation: f64,
    pub sigma_rotation: f64,
    pub sigma_friction: f64,
    pub seed: u64,
    pub algorithm: u32,
}

/// One grasp's approaches.
#[derive(Archive, Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct ApproachRecord {
    /// Bit `i`: approach angle `i` (of `angles`) is collision-free.
    pub free: u64,
    /// The chosen free angle, if any.
    pub best: Option<u32>,
    /// Clearance of the best angle (of the least bad one when none is free), metres, capped.
    pub clearance: f32,
    /// False when the grasp is wider than the gripper opens.
    pub fits: bool,
    /// Hand-aware robustness: perturbed samples where the hand reached the grasp without
    /// collision along the best approach and the grasp held, out of `hand_samples`.
    pub hand_successes: u32,
    pub hand_samples: u32,
}

//! The features stage (DESIGN 2.5): depthmap-gradient features at both contacts of every stored
//! grasp, read from the object's grid, one record per object.

use rayon::prelude::*;

use crate::features::{self, DepthmapParams};
use crate::math::Point3;
use crate::pipeline::options::BuildOptions;
use crate::pipeline::stage::{Inputs, Needs, Provenance, Shape, Stage, StageError};
use crate::records::v1::{FeatureParamsRecord, FeatureSetRecord, GraspRecord, ObjectRecord};
use crate::store::{ReadTx, Store, StoreError, WriteTx};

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
    // The same bytes as one update per field, gathered per grasp (BLAKE3's cost is per call).
    let mut buf = Vec::with_capacity(52);
    for g in grasps {
        buf.clear();
        buf.extend_from_slice(&g.id.to_le_bytes());
        for c in g.contacts.iter().flatten() {
            buf.extend_from_slice(&c.to_le_bytes());
        }
        h.update(&buf);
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

/// The depthmap window a parameters record stands for.
fn window(p: &FeatureParamsRecord) -> DepthmapParams {
    DepthmapParams {
        size: p.size as usize,
        window: p.window,
        standoff: p.standoff,
        max_depth: p.max_depth,
        sigma: p.sigma,
        orient_rays: p.orient_rays.map(|r| r as usize),
    }
}

pub struct Features;

impl Stage for Features {
    type Params = FeatureParamsRecord;
    /// The depthmap window, checked once.
    type Ctx = DepthmapParams;
    type Output = FeatureSetRecord;

    fn name(&self) -> &'static str {
        "features"
    }
    fn shape(&self) -> Shape {
        Shape::OneAtATime
    }
    fn needs(&self) -> Needs {
        Needs { mesh: false, sdf: true, grasps: true }
    }
    fn params(&self, opts: &BuildOptions) -> FeatureParamsRecord {
        params_record(&opts.features)
    }
    fn prepare(&self, _: &Store, opts: &BuildOptions) -> Result<DepthmapParams, StageError> {
        let w = window(&params_record(&opts.features));
        w.validate()?;
        Ok(w)
    }
    fn keys(&self, r: &ReadTx) -> Result<Vec<String>, StoreError> {
        r.feature_keys()
    }
    fn stored(
        &self,
        r: &ReadTx,
        key: &str,
    ) -> Result<Option<Provenance<FeatureParamsRecord>>, StoreError> {
        Ok(r.features_header(key)?.map(|f| Provenance {
            content_hash: f.content_hash,
            params: f.params,
            upstream: f.grasps_hash.to_vec(),
        }))
    }
    /// Ready once the object has grasps of its current content; the features must describe
    /// exactly those grasps.
    fn upstream(&self, r: &ReadTx, o: &ObjectRecord) -> Result<Option<Vec<u8>>, StoreError> {
        Ok(match r.grasps(&o.key) {
            Ok(Some(set)) if set.content_hash == o.content_hash => {
                Some(grasps_hash(&set.grasps).to_vec())
            }
            _ => None,
        })
    }
    fn compute(
        &self,
        w: &DepthmapParams,
        _: &FeatureParamsRecord,
        input: &Inputs<'_>,
    ) -> Result<FeatureSetRecord, StageError> {
        let set = input.grasps()?;
        Ok(feature_set(&input.sdf()?, &set.grasps, set.content_hash, w))
    }
    fn put(
        &self,
        tx: &mut WriteTx<'_>,
        key: &str,
        out: &FeatureSetRecord,
    ) -> Result<(), StoreError> {
        tx.put_features(key, out)
    }
}

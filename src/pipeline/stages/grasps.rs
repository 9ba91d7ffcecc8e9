//! The grasps stage (DESIGN 2.3): up to K antipodal parallel-jaw grasps per object, sampled on
//! its stored grid, one grasp set per object (labelled later by the quality stage).

use crate::grasp::antipodal::{self, SamplerParams};
use crate::pipeline::options::{BuildOptions, object_rng};
use crate::pipeline::stage::{Inputs, Needs, Provenance, Shape, Stage, StageError};
use crate::records::v1::{GraspParamsRecord, GraspRecord, GraspSetRecord, ObjectRecord};
use crate::store::{ReadTx, Store, StoreError, WriteTx};

/// Bump when the grasp sampler's output changes.
pub const GRASP_ALGORITHM: u32 = 1;

pub struct Grasps;

/// The parameters of the grasp sets a build with `opts` samples.
pub fn params(opts: &BuildOptions) -> GraspParamsRecord {
    GraspParamsRecord {
        sdf: super::sdf::params(opts),
        num_grasps: opts.sampler.num_grasps as u32,
        friction: opts.sampler.friction,
        max_width: opts.gripper.max_width,
        min_distance: opts.sampler.min_distance,
        attempts_per_grasp: opts.sampler.attempts_per_grasp as u32,
        seed: opts.seed,
        algorithm: GRASP_ALGORITHM,
    }
}

/// The sampler settings a grasp parameters record stands for.
fn sampler(p: &GraspParamsRecord) -> (SamplerParams, crate::grasp::Gripper) {
    (
        SamplerParams {
            num_grasps: p.num_grasps as usize,
            friction: p.friction,
            min_distance: p.min_distance,
            attempts_per_grasp: p.attempts_per_grasp as usize,
        },
        crate::grasp::Gripper { max_width: p.max_width },
    )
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

/// Samples the grasp set of one object on `view`, on the object's own random stream.
pub fn sample<V: ?Sized + crate::sdf::GridValues + Sync>(
    mesh: &crate::mesh::TriMesh,
    view: &crate::sdf::SdfView<'_, V>,
    want: &GraspParamsRecord,
    content_hash: [u8; 32],
) -> GraspSetRecord {
    let (sampler, gripper) = sampler(want);
    let mut rng = object_rng(want.seed, &content_hash, "grasps", 0);
    let sampled = antipodal::sample(mesh, view, &gripper, &sampler, &mut rng);
    grasp_set_record(&sampled, want.clone(), content_hash)
}

impl Stage for Grasps {
    type Params = GraspParamsRecord;
    type Ctx = ();
    type Output = GraspSetRecord;

    fn name(&self) -> &'static str {
        "grasps"
    }
    fn shape(&self) -> Shape {
        Shape::Batched
    }
    fn needs(&self) -> Needs {
        Needs { mesh: true, sdf: true, grasps: false }
    }
    fn params(&self, opts: &BuildOptions) -> GraspParamsRecord {
        params(opts)
    }
    fn prepare(&self, _: &Store, _: &BuildOptions) -> Result<(), StageError> {
        Ok(())
    }
    fn keys(&self, r: &ReadTx) -> Result<Vec<String>, StoreError> {
        r.grasp_keys()
    }
    fn stored(
        &self,
        r: &ReadTx,
        key: &str,
    ) -> Result<Option<Provenance<GraspParamsRecord>>, StoreError> {
        Ok(r.grasps(key)?.map(|set| Provenance {
            content_hash: set.content_hash,
            params: set.params,
            upstream: Vec::new(),
        }))
    }
    /// Ready once the object has a grid of its current content.
    fn upstream(&self, r: &ReadTx, o: &ObjectRecord) -> Result<Option<Vec<u8>>, StoreError> {
        let sdfs = r.sdfs()?;
        let ready = match sdfs.get(&o.key)? {
            Some(g) => g.record().is_ok_and(|rec| rec.content_hash == o.content_hash),
            None => false,
        };
        Ok(ready.then(Vec::new))
    }
    fn compute(
        &self,
        _: &(),
        want: &GraspParamsRecord,
        input: &Inputs<'_>,
    ) -> Result<GraspSetRecord, StageError> {
        Ok(sample(input.mesh()?, &input.sdf()?, want, input.content_hash))
    }
    fn put(&self, tx: &mut WriteTx<'_>, key: &str, out: &GraspSetRecord) -> Result<(), StoreError> {
        tx.put_grasps(key, out)
    }
}

//! The quality stage (DESIGN 2.4): P_F of every grasp from N Monte Carlo samples of object pose,
//! gripper pose and friction, with the unperturbed grasp's closure and Ferrari-Canny epsilon.
//! Objects run one at a time, their grasps in parallel; the labels go into the grasp set.

use rayon::prelude::*;

use crate::math::{Point3, Vector3};
use crate::pipeline::options::{BuildOptions, object_rng};
use crate::pipeline::stage::{Inputs, Needs, Provenance, Shape, Stage, StageError};
use crate::quality::robust::{self, RobustParams, Uncertainty};
use crate::quality::{Contact, WrenchParams};
use crate::records::v1::{
    GraspSetRecord, ObjectRecord, QualityParamsRecord, QualityRecord, QualitySetRecord,
};
use crate::sdf::{GridValues, SdfView};
use crate::store::{ReadTx, Store, StoreError, WriteTx};

/// Bump when the robust force-closure estimate changes.
pub const QUALITY_ALGORITHM: u32 = 1;

pub struct Quality;

/// The parameters of the labels a build with `opts` makes. The per-object torque scale and
/// torsional coefficient (derived from the mesh and the friction) are zero here: they are
/// stored with each object's labels but are not choices of the build.
pub fn params(opts: &BuildOptions) -> QualityParamsRecord {
    let u = &opts.quality.uncertainty;
    QualityParamsRecord {
        samples: opts.quality.samples as u32,
        friction: opts.sampler.friction,
        facets: opts.quality.facets as u32,
        sigma_translation: u.sigma_translation,
        sigma_rotation: u.sigma_rotation,
        sigma_friction: u.sigma_friction,
        torque_scale: 0.0,
        torsional_friction: 0.0,
        seed: opts.seed,
        algorithm: QUALITY_ALGORITHM,
    }
}

/// `p` without its per-object values, as [`params`] gives it.
fn declared(p: &QualityParamsRecord) -> QualityParamsRecord {
    QualityParamsRecord { torque_scale: 0.0, torsional_friction: 0.0, ..p.clone() }
}

/// The torque scaling length of an object: the largest distance from its centre of mass (the
/// canonical origin) to a vertex, so torques and forces are of comparable size.
pub fn torque_scale(mesh: &crate::mesh::TriMesh) -> f64 {
    mesh.vertices.iter().map(|v| v.coords.norm()).fold(0.0, f64::max).max(1e-6)
}

/// Labels every grasp of one set: Z of N perturbed samples, P_F, and the unperturbed grasp's
/// closure and Ferrari-Canny epsilon. The jaws re-close from the opening the grasps were sampled
/// with. Grasps run in parallel, each on its own random stream, so the result does not depend
/// on the thread count.
pub fn label_grasps<V: ?Sized + GridValues + Sync>(
    view: &SdfView<'_, V>,
    set: &GraspSetRecord,
    torque_scale: f64,
    want: &QualityParamsRecord,
) -> QualitySetRecord {
    let wrench = WrenchParams {
        cone_facets: want.facets as usize,
        ..WrenchParams::new(Point3::origin(), torque_scale)
    };
    let params = RobustParams {
        samples: want.samples as usize,
        friction: want.friction,
        uncertainty: Uncertainty {
            sigma_translation: want.sigma_translation,
            sigma_rotation: want.sigma_rotation,
            sigma_friction: want.sigma_friction,
        },
        wrench,
        gripper: crate::grasp::Gripper { max_width: set.params.max_width },
    };
    let labels = set
        .grasps
        .par_iter()
        .map(|g| {
            let grasp =
                crate::grasp::Grasp { center: Point3::from(g.center), axis: Vector3::from(g.axis) };
            let mut rng = object_rng(want.seed, &set.content_hash, "quality", g.id as u64);
            let (z, n) = robust::robust_closure(view, &grasp, &params, &mut rng);
            let c =
                |i: usize| Contact::new(Point3::from(g.contacts[i]), Vector3::from(g.normals[i]));
            let (closure, epsilon) =
                crate::quality::grasp_closure(&c(0), &c(1), want.friction, &wrench)
                    .unwrap_or((false, 0.0));
            QualityRecord {
                successes: z,
                samples: n,
                pf: if n > 0 { z as f64 / n as f64 } else { 0.0 },
                epsilon,
                closure,
            }
        })
        .collect();
    QualitySetRecord {
        params: QualityParamsRecord {
            torque_scale,
            torsional_friction: wrench.torsion.gamma(want.friction),
            ..want.clone()
        },
        labels,
    }
}

impl Stage for Quality {
    type Params = QualityParamsRecord;
    type Ctx = ();
    type Output = GraspSetRecord;

    fn name(&self) -> &'static str {
        "quality"
    }
    fn shape(&self) -> Shape {
        Shape::OneAtATime
    }
    fn needs(&self) -> Needs {
        Needs { mesh: true, sdf: true, grasps: true }
    }
    fn params(&self, opts: &BuildOptions) -> QualityParamsRecord {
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
    ) -> Result<Option<Provenance<QualityParamsRecord>>, StoreError> {
        Ok(r.grasps(key)?.and_then(|set| {
            let q = set.quality?;
            Some(Provenance {
                content_hash: set.content_hash,
                params: declared(&q.params),
                upstream: Vec::new(),
            })
        }))
    }
    /// Ready once the object has grasps sampled from its current content.
    fn upstream(&self, r: &ReadTx, o: &ObjectRecord) -> Result<Option<Vec<u8>>, StoreError> {
        Ok(match r.grasps(&o.key) {
            Ok(Some(set)) if set.content_hash == o.content_hash => Some(Vec::new()),
            _ => None,
        })
    }
    fn compute(
        &self,
        _: &(),
        want: &QualityParamsRecord,
        input: &Inputs<'_>,
    ) -> Result<GraspSetRecord, StageError> {
        let mut set = input.grasps()?.clone();
        set.quality = Some(label_grasps(&input.sdf()?, &set, torque_scale(input.mesh()?), want));
        Ok(set)
    }
    fn put(&self, tx: &mut WriteTx<'_>, key: &str, out: &GraspSetRecord) -> Result<(), StoreError> {
        tx.put_grasps(key, out)
    }
}

//! The antipodal grasp sampler (DESIGN 2.3): contact c1 uniform on the surface, closing direction
//! uniform in the friction cone at c1, c2 on the line through c1, kept when both contacts found by
//! closing the jaws are antipodal, the width fits, and no kept grasp is nearly the same.

use rand::{Rng, RngExt};

use super::{CloseFailure, Contact, Grasp, Gripper, close_jaws, inward_normal, is_antipodal};
use crate::math::{Point3, Real, Vector3, tangent_basis};
use crate::mesh::TriMesh;
use crate::sdf::{GridValues, SdfView};

/// Sampler settings; the defaults are the paper's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SamplerParams {
    /// K: grasps wanted per object.
    pub num_grasps: usize,
    /// Mean friction coefficient mu used for the cone.
    pub friction: Real,
    /// Candidate draws allowed per wanted grasp before giving up.
    pub attempts_per_grasp: usize,
    /// Two grasps closer than this (see [`grasp_distance`]) are near-duplicates, metres.
    pub min_distance: Real,
}

impl Default for SamplerParams {
    fn default() -> Self {
        SamplerParams {
            num_grasps: 250,
            friction: 0.5,
            attempts_per_grasp: 20,
            min_distance: 0.003,
        }
    }
}

/// One kept grasp with the contacts its jaws close on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampledGrasp {
    pub grasp: Grasp,
    pub contacts: [Contact; 2],
    /// Distance between the contacts, metres.
    pub width: Real,
}

/// Why candidates were thrown away, for telling the user why an object got few grasps.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Rejections {
    pub too_wide: usize,
    pub missed: usize,
    pub not_antipodal: usize,
    pub too_thin: usize,
    pub duplicate: usize,
}

/// The sampler's result.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Sampled {
    pub grasps: Vec<SampledGrasp>,
    pub attempts: usize,
    pub rejected: Rejections,
}

/// The reasons a candidate is thrown away, as the build's summary groups objects short of
/// grasps by them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Reason {
    TooWide,
    Missed,
    NotAntipodal,
    TooThin,
    Duplicate,
}

impl Reason {
    pub const ALL: [Reason; 5] =
        [Reason::TooWide, Reason::Missed, Reason::NotAntipodal, Reason::TooThin, Reason::Duplicate];

    /// The clause the stored shortfall sentence uses (frozen: stored grasp sets carry it).
    pub fn sentence(self) -> &'static str {
        match self {
            Reason::TooWide => "the object is wider than the gripper along most candidate axes",
            Reason::Missed => "closing jaws missed the surface",
            Reason::NotAntipodal => "contacts were not antipodal within the friction cone",
            Reason::TooThin => "the object is thinner than the grid resolves",
            Reason::Duplicate => "further candidates duplicated grasps already kept",
        }
    }

    /// A short name for summaries and JSON.
    pub fn code(self) -> &'static str {
        match self {
            Reason::TooWide => "too_wide",
            Reason::Missed => "missed",
            Reason::NotAntipodal => "not_antipodal",
            Reason::TooThin => "too_thin",
            Reason::Duplicate => "duplicate",
        }
    }

    /// What to try next when most candidates fail this way.
    pub fn advice(self) -> &'static str {
        match self {
            Reason::TooWide => {
                "too wide for the gripper: build with a larger --gripper-width, or re-import \
                 without --scanned so the object is rescaled to fit"
            }
            Reason::Missed => {
                "jaws missed the surface (open or inside-out mesh?): check `dexnet show KEY` for \
                 watertight and try a larger --sdf-dim"
            }
            Reason::NotAntipodal => {
                "not antipodal within the friction cone: build with a higher --friction, or more \
                 candidates with --grasps"
            }
            Reason::TooThin => "thinner than the grid resolves: build with a larger --sdf-dim",
            Reason::Duplicate => {
                "few distinct grasps exist on so small or simple a shape: ask for fewer --grasps"
            }
        }
    }

    /// The main reason a stored shortfall sentence names.
    pub fn of_shortfall(s: &str) -> Option<Reason> {
        let rest = s.split_once("mostly ")?.1;
        Reason::ALL.into_iter().find(|r| rest.starts_with(r.sentence()))
    }
}

impl Rejections {
    fn count(&self, r: Reason) -> usize {
        match r {
            Reason::TooWide => self.too_wide,
            Reason::Missed => self.missed,
            Reason::NotAntipodal => self.not_antipodal,
            Reason::TooThin => self.too_thin,
            Reason::Duplicate => self.duplicate,
        }
    }

    /// The reason most candidates were thrown away for (the first of [`Reason::ALL`] on a tie).
    pub fn main(&self) -> Reason {
        let mut best = Reason::TooWide;
        for r in Reason::ALL {
            if self.count(r) > self.count(best) {
                best = r;
            }
        }
        best
    }
}

impl Sampled {
    /// A sentence saying why fewer grasps than wanted were found, if so.
    pub fn shortfall(&self, wanted: usize) -> Option<String> {
        if self.grasps.len() >= wanted {
            return None;
        }
        let main = self.rejected.main();
        Some(format!(
            "{} of {wanted} grasps after {} candidates: mostly {} ({} of {})",
            self.grasps.len(),
            self.attempts,
            main.sentence(),
            self.rejected.count(main),
            self.attempts
        ))
    }
}

/// Distance between grasps: centre distance plus the gripper width times how far the axes are
/// from parallel (`1 - |a1 . a2|`), so grasps that differ only by a small tilt are duplicates.
pub fn grasp_distance(a: &Grasp, b: &Grasp, gripper: &Gripper) -> Real {
    (a.center - b.center).norm() + gripper.max_width * (1.0 - a.axis.dot(&b.axis).abs())
}

/// Samples up to `params.num_grasps` antipodal grasps. Deterministic for a given `rng` state.
pub fn sample<V: ?Sized + GridValues, R: Rng>(
    mesh: &TriMesh,
    sdf: &SdfView<'_, V>,
    gripper: &Gripper,
    params: &SamplerParams,
    rng: &mut R,
) -> Sampled {
    let mut out = Sampled::default();
    let Some(surface) = SurfaceSampler::new(mesh) else { return out };
    let cone_cos = (1.0 / (1.0 + params.friction * params.friction)).sqrt();
    let min_width = 2.0 * sdf.voxel_size();
    let budget = params.num_grasps.saturating_mul(params.attempts_per_grasp);
    while out.grasps.len() < params.num_grasps && out.attempts < budget {
        out.attempts += 1;
        let c1 = surface.sample(mesh, rng);
        let Some(n1) = inward_normal(sdf, &c1) else {
            out.rejected.missed += 1;
            continue;
        };
        let v = cone_direction(&n1, cone_cos, rng);
        // c2: the first surface met coming back from the far end of the line c1 + t v.
        let far = c1 + v * gripper.max_width;
        if sdf.value(&far) <= 0.0 {
            out.rejected.too_wide += 1;
            continue;
        }
        let Some((t, c2)) = sdf.find_zero_crossing(&far, &(-v), gripper.max_width) else {
            out.rejected.missed += 1;
            continue;
        };
        if gripper.max_width - t < min_width {
            out.rejected.too_thin += 1;
            continue;
        }
        let grasp = Grasp { center: nalgebra::center(&c1, &c2), axis: v };
        let contacts = match close_jaws(sdf, &grasp, gripper) {
            Ok(c) => c,
            Err(CloseFailure::TooWide) => {
                out.rejected.too_wide += 1;
                continue;
            }
            Err(_) => {
                out.rejected.missed += 1;
                continue;
            }
        };
        if !is_antipodal(&grasp, &contacts, params.friction) {
            out.rejected.not_antipodal += 1;
            continue;
        }
        let width = (contacts[1].point - contacts[0].point).norm();
        if width < min_width {
            out.rejected.too_thin += 1;
            continue;
        }
        // Centre the grasp between its real contacts.
        let grasp =
            Grasp { center: nalgebra::center(&contacts[0].point, &contacts[1].point), axis: v };
        if out
            .grasps
            .iter()
            .any(|g| grasp_distance(&g.grasp, &grasp, gripper) < params.min_distance)
        {
            out.rejected.duplicate += 1;
            continue;
        }
        out.grasps.push(SampledGrasp { grasp, contacts, width });
    }
    out
}

/// A direction uniformly distributed (by solid angle) in the cone of half-angle `acos(cos_max)`
/// around the unit vector `axis`.
pub fn cone_direction<R: Rng>(axis: &Vector3, cos_max: Real, rng: &mut R) -> Vector3 {
    let cos_t = 1.0 - rng.random::<Real>() * (1.0 - cos_max);
    let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
    let phi = std::f64::consts::TAU * rng.random::<Real>();
    let (t1, t2) = tangent_basis(axis);
    (axis * cos_t + (t1 * phi.cos() + t2 * phi.sin()) * sin_t).normalize()
}

/// Area-weighted uniform sampling of points on the triangles.
struct SurfaceSampler {
    cdf: Vec<Real>,
}

impl SurfaceSampler {
    fn new(mesh: &TriMesh) -> Option<Self> {
        let mut acc = 0.0;
        let cdf: Vec<Real> = (0..mesh.faces.len())
            .map(|f| {
                let [a, b, c] = mesh.triangle(f);
                acc += 0.5 * (b - a).cross(&(c - a)).norm();
                acc
            })
            .collect();
        (acc > 0.0).then_some(SurfaceSampler { cdf })
    }

    fn sample<R: Rng>(&self, mesh: &TriMesh, rng: &mut R) -> Point3 {
        let total = *self.cdf.last().unwrap_or(&0.0);
        let u = rng.random::<Real>() * total;
        let f = self.cdf.partition_point(|&c| c < u).min(self.cdf.len() - 1);
        let [a, b, c] = mesh.triangle(f);
        let (r1, r2) = (rng.random::<Real>().sqrt(), rng.random::<Real>());
        Point3::from(a.coords * (1.0 - r1) + b.coords * (r1 * (1.0 - r2)) + c.coords * (r1 * r2))
    }
}

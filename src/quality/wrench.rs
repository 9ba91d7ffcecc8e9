//! Contact wrenches: the discretised friction cone of a soft-finger contact, as the unit wrenches
//! whose convex hull the closure and Ferrari–Canny metrics test (DESIGN 2.4).
//!
//! Conventions, which `tools/make_closure_fixture.py` repeats line for line:
//!
//! - A [`Contact`]'s `normal` is the unit surface normal pointing **into** the object, the
//!   direction the finger pushes. Any finite nonzero vector is accepted and normalised here.
//! - The tangent basis `(t1, t2)` of `n` is [`tangent_basis`]: the branchless construction of
//!   Duff et al., "Building an Orthonormal Basis, Revisited" (JCGT 2017). It depends on `n` alone,
//!   is right-handed (`t1 x t2 = n`), and is continuous everywhere except across `n.z = 0`.
//! - Cone edge `k` of `l` is `f_k = n + mu (cos(2 pi k / l) t1 + sin(2 pi k / l) t2)`: the normal
//!   force has unit magnitude and the edges lie on the cone boundary, so the polyhedral cone is
//!   inscribed in the Coulomb cone (as in Dex-Net's `Contact3D.friction_cone`).
//! - Its torque is `tau_k = ((p - com) / rho) x f_k`, where `rho`
//!   ([`WrenchParams::torque_scaling`]) is a characteristic length of the object in metres, so
//!   forces and torques are both dimensionless and comparable. Dex-Net multiplies torques by
//!   `torque_scaling = 1 / median(bbox max corner)` (about half the median extent of a box-centred
//!   mesh); we take the length itself as a parameter and suggest the largest distance from the
//!   centre of mass to the mesh.
//! - A soft finger adds two torsional wrenches, force 0 and torque `+-(gamma / rho) n`, with
//!   `gamma` the largest torsional moment per unit normal force (metres), like Dex-Net's
//!   `grasp_matrix` with `soft_fingers=True`. See [`Torsion`] for how `gamma` is chosen; the
//!   default is a uniform pressure disc of radius 5 mm (Dex-Net's `finger_radius`),
//!   `gamma = (2/3) mu r`.
//!
//! The torsional wrenches are generators of their own, not tied to the normal force (as in
//! Dex-Net's grasp matrix), which has two consequences worth knowing. A grasp whose line leaves a
//! friction cone can still be in closure when the torsional moments balance the off-axis squeeze.
//! And since `+-gamma n` average to zero, the origin is always in the hull of a soft-finger set: a
//! grasp that is not in closure has the origin exactly on the hull boundary, never outside it.
//!
//! Wrenches are `[f64; 6]`, force first then torque. The order is: the `l` cone edges, then
//! `+gamma n`, then `-gamma n`. Force closure does not depend on `rho > 0` or `gamma > 0` (both
//! only rescale generators of the wrench cone); Ferrari–Canny epsilon does.

use crate::math::{Point3, Real};

/// A contact wrench: force `[0..3]`, torque divided by the torque scaling `[3..6]`.
pub type Wrench = [Real; 6];

/// The paper's number of friction-cone facets, `l = 8`.
pub const DEFAULT_CONE_FACETS: usize = 8;

/// Dex-Net's finger (contact patch) radius in metres, used by the default [`Torsion`].
pub const DEFAULT_PATCH_RADIUS: Real = 0.005;

/// Capacity of a [`WrenchSet`]: three soft contacts with 16 facets each (54) fit.
pub const MAX_WRENCHES: usize = 64;

/// One point contact on the object, in the object's frame: the grasp module's type, which the
/// jaw-closing search produces.
pub use crate::grasp::Contact;

/// How the torsional friction coefficient `gamma` (metres) of a soft finger is chosen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Torsion {
    /// Hard finger: point contact with friction, no torsional wrenches.
    None,
    /// Soft finger with this `gamma`, independent of the friction coefficient.
    Fixed(Real),
    /// Soft finger whose contact is a disc of this radius (metres) under uniform pressure, whose
    /// limit moment per unit normal force is `gamma = (2/3) mu radius`. The default, with
    /// [`DEFAULT_PATCH_RADIUS`].
    UniformPatch { radius: Real },
    /// Dex-Net's `grasp_matrix`: `gamma = pi r^2 mu`. It is an area rather than a length (so it is
    /// about 100 times smaller than `UniformPatch` at r = 5 mm); kept for comparing epsilon with
    /// Dex-Net numbers.
    DexNet { finger_radius: Real },
}

impl Torsion {
    /// The torsional coefficient `gamma` for friction coefficient `mu`; 0 for a hard finger.
    pub fn gamma(&self, mu: Real) -> Real {
        match *self {
            Torsion::None => 0.0,
            Torsion::Fixed(gamma) => gamma,
            Torsion::UniformPatch { radius } => 2.0 / 3.0 * mu * radius,
            Torsion::DexNet { finger_radius } => {
                std::f64::consts::PI * finger_radius * finger_radius * mu
            }
        }
    }

    /// Whether the contact gets the two torsional wrenches.
    pub fn is_soft(&self) -> bool {
        !matches!(self, Torsion::None)
    }
}

/// Everything about the contact model except the friction coefficient, which the Monte Carlo
/// loop perturbs per sample and so is passed separately.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WrenchParams {
    /// Facets `l` of each discretised friction cone (at least 3).
    pub cone_facets: usize,
    /// Centre of mass, the reference point of the torques, in the contacts' frame.
    pub center_of_mass: Point3,
    /// Torque scaling length `rho` in metres (torques are divided by it). Use a characteristic
    /// length of the object such as the largest distance from the centre of mass to the mesh.
    pub torque_scaling: Real,
    /// Soft-finger model.
    pub torsion: Torsion,
}

impl WrenchParams {
    /// The paper's model: `l = 8` facets, soft fingers with a 5 mm uniform-pressure patch.
    pub fn new(center_of_mass: Point3, torque_scaling: Real) -> Self {
        Self {
            cone_facets: DEFAULT_CONE_FACETS,
            center_of_mass,
            torque_scaling,
            torsion: Torsion::UniformPatch { radius: DEFAULT_PATCH_RADIUS },
        }
    }

    /// Wrenches one contact contributes: `l`, plus 2 for a soft finger.
    pub fn wrenches_per_contact(&self) -> usize {
        self.cone_facets + if self.torsion.is_soft() { 2 } else { 0 }
    }

    /// Checks the parameters for friction coefficient `mu`.
    pub fn validate(&self, mu: Real) -> Result<(), WrenchError> {
        if !(mu.is_finite() && mu >= 0.0) {
            return Err(WrenchError::Friction { mu });
        }
        if self.cone_facets < 3 {
            return Err(WrenchError::ConeFacets { facets: self.cone_facets });
        }
        let rho = self.torque_scaling;
        if !(rho.is_finite() && rho > 0.0) {
            return Err(WrenchError::TorqueScaling { rho });
        }
        let com = self.center_of_mass;
        if !(com.x.is_finite() && com.y.is_finite() && com.z.is_finite()) {
            return Err(WrenchError::CenterOfMass { com: [com.x, com.y, com.z] });
        }
        let gamma = self.torsion.gamma(mu);
        if !(gamma.is_finite() && gamma >= 0.0) {
            return Err(WrenchError::Torsion { gamma });
        }
        Ok(())
    }
}

/// Why a wrench set could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum WrenchError {
    #[error("friction coefficient {mu} must be finite and non-negative")]
    Friction { mu: Real },
    #[error("a friction cone needs at least 3 facets, got {facets}")]
    ConeFacets { facets: usize },
    #[error(
        "torque scaling length {rho} must be finite and positive; \
         pass the object's characteristic length in metres"
    )]
    TorqueScaling { rho: Real },
    #[error("centre of mass {com:?} must be finite")]
    CenterOfMass { com: [Real; 3] },
    #[error("torsional friction coefficient {gamma} must be finite and non-negative")]
    Torsion { gamma: Real },
    #[error("contact point {point:?} must be finite")]
    Point { point: [Real; 3] },
    #[error("contact normal {normal:?} must be finite and nonzero")]
    Normal { normal: [Real; 3] },
    #[error(
        "a wrench set holds at most {capacity} wrenches; \
         collect larger sets in a Vec with push_contact_wrenches"
    )]
    Capacity { capacity: usize },
}

pub use crate::math::tangent_basis;

/// Calls `emit` with each wrench of one contact, in the documented order, after validating.
fn emit_contact_wrenches(
    contact: &Contact,
    mu: Real,
    params: &WrenchParams,
    mut emit: impl FnMut(Wrench),
) -> Result<(), WrenchError> {
    params.validate(mu)?;
    let p = contact.point;
    if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
        return Err(WrenchError::Point { point: [p.x, p.y, p.z] });
    }
    let raw = contact.normal;
    let norm = raw.norm();
    if !(norm.is_finite() && norm > 0.0) {
        return Err(WrenchError::Normal { normal: [raw.x, raw.y, raw.z] });
    }
    let n = raw / norm;
    let (t1, t2) = tangent_basis(&n);
    let arm = (p - params.center_of_mass) / params.torque_scaling;
    let l = params.cone_facets;
    // The edge directions come from one sin_cos and a rotation recurrence, not l calls: this runs
    // in the Monte Carlo inner loop. The recurrence drifts by a few ulps over l steps, far below
    // the 1e-12 at which the fixture compares wrenches with numpy's cos/sin.
    let (s1, c1) = (2.0 * std::f64::consts::PI / l as Real).sin_cos();
    let (mut c, mut s) = (1.0, 0.0);
    for _ in 0..l {
        let f = n + (t1 * c + t2 * s) * mu;
        let tau = arm.cross(&f);
        emit([f.x, f.y, f.z, tau.x, tau.y, tau.z]);
        (c, s) = (c * c1 - s * s1, s * c1 + c * s1);
    }
    if params.torsion.is_soft() {
        let t = n * (params.torsion.gamma(mu) / params.torque_scaling);
        emit([0.0, 0.0, 0.0, t.x, t.y, t.z]);
        emit([0.0, 0.0, 0.0, -t.x, -t.y, -t.z]);
    }
    Ok(())
}

/// Appends one contact's wrenches to `out` (no allocation once `out` has the capacity).
pub fn push_contact_wrenches(
    out: &mut Vec<Wrench>,
    contact: &Contact,
    mu: Real,
    params: &WrenchParams,
) -> Result<(), WrenchError> {
    out.reserve(params.wrenches_per_contact());
    let start = out.len();
    let result = emit_contact_wrenches(contact, mu, params, |w| out.push(w));
    if result.is_err() {
        out.truncate(start);
    }
    result
}

/// A fixed-capacity wrench set on the stack, for the allocation-free Monte Carlo loop.
#[derive(Clone, Debug)]
pub struct WrenchSet {
    len: usize,
    wrenches: [Wrench; MAX_WRENCHES],
}

impl Default for WrenchSet {
    fn default() -> Self {
        Self::new()
    }
}

impl WrenchSet {
    pub const fn new() -> Self {
        Self { len: 0, wrenches: [[0.0; 6]; MAX_WRENCHES] }
    }

    /// The wrench set of all `contacts`, each with friction coefficient `mu`.
    pub fn from_contacts(
        contacts: &[Contact],
        mu: Real,
        params: &WrenchParams,
    ) -> Result<Self, WrenchError> {
        let mut set = Self::new();
        for contact in contacts {
            set.push_contact(contact, mu, params)?;
        }
        Ok(set)
    }

    /// Appends one contact's wrenches; on error the set is unchanged.
    pub fn push_contact(
        &mut self,
        contact: &Contact,
        mu: Real,
        params: &WrenchParams,
    ) -> Result<(), WrenchError> {
        if self.len + params.wrenches_per_contact() > MAX_WRENCHES {
            return Err(WrenchError::Capacity { capacity: MAX_WRENCHES });
        }
        let start = self.len;
        let mut len = self.len;
        let wrenches = &mut self.wrenches;
        let result = emit_contact_wrenches(contact, mu, params, |w| {
            wrenches[len] = w;
            len += 1;
        });
        self.len = if result.is_ok() { len } else { start };
        result
    }

    /// Appends one wrench.
    pub fn push(&mut self, wrench: Wrench) -> Result<(), WrenchError> {
        if self.len == MAX_WRENCHES {
            return Err(WrenchError::Capacity { capacity: MAX_WRENCHES });
        }
        self.wrenches[self.len] = wrench;
        self.len += 1;
        Ok(())
    }

    pub fn clear(&mut self) {
        self.len = 0;
    }

    #[inline]
    pub fn len(&self) -> usize {
        self.len
    }

    #[inline]
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    #[inline]
    pub fn as_slice(&self) -> &[Wrench] {
        &self.wrenches[..self.len]
    }
}

impl std::ops::Deref for WrenchSet {
    type Target = [Wrench];

    #[inline]
    fn deref(&self) -> &[Wrench] {
        self.as_slice()
    }
}

impl AsRef<[Wrench]> for WrenchSet {
    #[inline]
    fn as_ref(&self) -> &[Wrench] {
        self.as_slice()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vector3;
    use crate::quality::testutil::{Fixture, Rng};
    use approx::assert_relative_eq;

    fn unit(rng: &mut Rng) -> Vector3 {
        loop {
            let v = Vector3::new(rng.normal(), rng.normal(), rng.normal());
            if v.norm() > 1e-3 {
                return v.normalize();
            }
        }
    }

    #[test]
    fn tangent_basis_is_orthonormal_and_right_handed() {
        let mut rng = Rng::new(1);
        let mut normals =
            vec![Vector3::x(), -Vector3::x(), Vector3::y(), Vector3::z(), -Vector3::z()];
        normals.push(Vector3::new(1.0, 0.0, 1e-300).normalize());
        normals.push(Vector3::new(0.0, 1.0, -0.0));
        normals.extend((0..1000).map(|_| unit(&mut rng)));
        for n in normals {
            let (t1, t2) = tangent_basis(&n);
            assert_relative_eq!(t1.norm(), 1.0, epsilon = 1e-14);
            assert_relative_eq!(t2.norm(), 1.0, epsilon = 1e-14);
            assert!(
                t1.dot(&n).abs() < 1e-14 && t2.dot(&n).abs() < 1e-14 && t1.dot(&t2).abs() < 1e-14
            );
            assert_relative_eq!(t1.cross(&t2), n, epsilon = 1e-14);
        }
    }

    #[test]
    fn cone_edges_lie_on_the_coulomb_cone_and_average_to_the_normal() {
        let mut rng = Rng::new(2);
        for _ in 0..200 {
            let n = unit(&mut rng);
            let contact =
                Contact::new(Point3::new(rng.normal(), rng.normal(), rng.normal()), n * 3.0);
            let com = Point3::new(rng.normal(), rng.normal(), rng.normal());
            let mu = rng.uniform() * 1.5;
            let mut params = WrenchParams::new(com, 0.05 + rng.uniform());
            params.cone_facets = 3 + (rng.next_u64() % 14) as usize;
            let mut out = Vec::new();
            push_contact_wrenches(&mut out, &contact, mu, &params).unwrap();
            let l = params.cone_facets;
            assert_eq!(out.len(), l + 2);
            let arm = (contact.point - com) / params.torque_scaling;
            let mut mean = Vector3::zeros();
            for (k, w) in out[..l].iter().enumerate() {
                let f = Vector3::new(w[0], w[1], w[2]);
                assert_relative_eq!(f.dot(&n), 1.0, epsilon = 1e-13);
                assert_relative_eq!((f - n).norm(), mu, epsilon = 1e-13);
                let (t1, t2) = tangent_basis(&n);
                let theta = 2.0 * std::f64::consts::PI * k as Real / l as Real;
                let expected = n + (t1 * theta.cos() + t2 * theta.sin()) * mu;
                assert_relative_eq!(f, expected, epsilon = 1e-13);
                assert_relative_eq!(Vector3::new(w[3], w[4], w[5]), arm.cross(&f), epsilon = 1e-13);
                mean += f / l as Real;
            }
            assert_relative_eq!(mean, n, epsilon = 1e-13);
            let gamma = 2.0 / 3.0 * mu * DEFAULT_PATCH_RADIUS / params.torque_scaling;
            let plus = out[l];
            let minus = out[l + 1];
            assert_eq!(&plus[..3], &[0.0; 3]);
            assert_relative_eq!(
                Vector3::new(plus[3], plus[4], plus[5]),
                n * gamma,
                epsilon = 1e-15
            );
            assert_relative_eq!(
                Vector3::new(minus[3], minus[4], minus[5]),
                -n * gamma,
                epsilon = 1e-15
            );
        }
    }

    #[test]
    fn torsion_models_give_documented_gammas() {
        assert_eq!(Torsion::None.gamma(0.5), 0.0);
        assert_eq!(Torsion::Fixed(0.01).gamma(0.5), 0.01);
        assert_relative_eq!(
            Torsion::UniformPatch { radius: 0.006 }.gamma(0.5),
            0.002,
            epsilon = 1e-18
        );
        assert_relative_eq!(
            Torsion::DexNet { finger_radius: 0.005 }.gamma(0.5),
            std::f64::consts::PI * 0.005 * 0.005 * 0.5,
            epsilon = 1e-18
        );
        let mut params = WrenchParams::new(Point3::origin(), 0.1);
        params.torsion = Torsion::None;
        assert_eq!(params.wrenches_per_contact(), 8);
        let set =
            WrenchSet::from_contacts(&[Contact::new(Point3::origin(), Vector3::x())], 0.5, &params)
                .unwrap();
        assert_eq!(set.len(), 8);
    }

    #[test]
    fn invalid_inputs_are_errors_and_leave_outputs_unchanged() {
        let good = Contact::new(Point3::new(0.1, 0.0, 0.0), -Vector3::x());
        let params = WrenchParams::new(Point3::origin(), 0.1);
        let mut out = vec![[1.0; 6]];
        let mut set = WrenchSet::new();
        set.push([2.0; 6]).unwrap();
        let cases: Vec<(Contact, Real, WrenchParams, WrenchError)> = vec![
            (good, -0.1, params, WrenchError::Friction { mu: -0.1 }),
            (
                good,
                0.5,
                WrenchParams { cone_facets: 2, ..params },
                WrenchError::ConeFacets { facets: 2 },
            ),
            (
                good,
                0.5,
                WrenchParams { torque_scaling: 0.0, ..params },
                WrenchError::TorqueScaling { rho: 0.0 },
            ),
            (
                good,
                0.5,
                WrenchParams { torsion: Torsion::Fixed(-1.0), ..params },
                WrenchError::Torsion { gamma: -1.0 },
            ),
            (
                Contact::new(good.point, Vector3::zeros()),
                0.5,
                params,
                WrenchError::Normal { normal: [0.0; 3] },
            ),
        ];
        for (contact, mu, params, expected) in cases {
            assert_eq!(
                push_contact_wrenches(&mut out, &contact, mu, &params),
                Err(expected.clone())
            );
            assert_eq!(set.push_contact(&contact, mu, &params), Err(expected));
            assert_eq!(out, vec![[1.0; 6]]);
            assert_eq!(set.as_slice(), &[[2.0; 6]]);
        }
        assert!(matches!(
            push_contact_wrenches(&mut out, &good, Real::NAN, &params),
            Err(WrenchError::Friction { .. })
        ));
        let nan_point = Contact::new(Point3::new(Real::NAN, 0.0, 0.0), Vector3::x());
        assert!(matches!(
            set.push_contact(&nan_point, 0.5, &params),
            Err(WrenchError::Point { .. })
        ));
        let nan_com =
            WrenchParams { center_of_mass: Point3::new(0.0, Real::INFINITY, 0.0), ..params };
        assert!(matches!(
            set.push_contact(&good, 0.5, &nan_com),
            Err(WrenchError::CenterOfMass { .. })
        ));
    }

    #[test]
    fn wrench_set_refuses_to_overflow() {
        let params = WrenchParams::new(Point3::origin(), 0.1);
        let contact = Contact::new(Point3::new(0.1, 0.0, 0.0), -Vector3::x());
        let mut set = WrenchSet::new();
        for _ in 0..MAX_WRENCHES / 10 {
            set.push_contact(&contact, 0.5, &params).unwrap();
        }
        assert_eq!(set.len(), 60);
        assert_eq!(
            set.push_contact(&contact, 0.5, &params),
            Err(WrenchError::Capacity { capacity: MAX_WRENCHES })
        );
        assert_eq!(set.len(), 60);
        for _ in 60..MAX_WRENCHES {
            set.push([0.0; 6]).unwrap();
        }
        assert_eq!(set.push([0.0; 6]), Err(WrenchError::Capacity { capacity: MAX_WRENCHES }));
        set.clear();
        assert!(set.is_empty());
    }

    /// The fixture's contact-built sets were made by the Python generator with the same formulas:
    /// rebuilding them here must reproduce every wrench.
    #[test]
    fn wrenches_match_the_python_generator() {
        let fixture = Fixture::load();
        let mut checked = 0;
        for set in fixture.sets.iter() {
            let Some(geometry) = &set.contacts else {
                continue;
            };
            let params = WrenchParams {
                cone_facets: geometry.cone_facets,
                center_of_mass: geometry.center_of_mass,
                torque_scaling: geometry.torque_scaling,
                torsion: if geometry.soft { Torsion::Fixed(geometry.gamma) } else { Torsion::None },
            };
            let mut out = Vec::new();
            for contact in &geometry.contacts {
                push_contact_wrenches(&mut out, contact, geometry.mu, &params).unwrap();
            }
            let expected = fixture.wrenches(set);
            assert_eq!(out.len(), expected.len(), "set {}", set.index);
            for (a, b) in out.iter().zip(expected) {
                for k in 0..6 {
                    assert!(
                        (a[k] - b[k]).abs() <= 1e-12 * (1.0 + b[k].abs()),
                        "set {}: {a:?} vs {b:?}",
                        set.index
                    );
                }
            }
            checked += 1;
        }
        assert!(checked >= 300, "only {checked} contact-built sets in the fixture");
    }
}

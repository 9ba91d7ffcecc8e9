//! Grasp quality (DESIGN 2.4): contact wrenches of soft-finger contacts, the force-closure test
//! that the Monte Carlo estimate of P_F runs per sample, and the Ferrari–Canny L1 epsilon.
//!
//! - [`wrench`]: [`Contact`], [`WrenchParams`], the friction-cone discretisation, torque scaling
//!   and soft-finger conventions, and the stack-allocated [`WrenchSet`].
//! - [`force_closure`](mod@force_closure): an exact 6-D test, a ray-shooting LP without allocation.
//! - [`ferrari_canny`]: the distance from the origin to the nearest hull facet.
//!
//! Uses only `crate::math`; contacts come from the grasp module's jaw closing, not from here.

pub mod ferrari_canny;
pub mod force_closure;
pub mod robust;
pub mod wrench;

pub use ferrari_canny::ferrari_canny_l1;
pub use force_closure::{CLOSURE_TOL, force_closure};
pub use wrench::{
    Contact, DEFAULT_CONE_FACETS, DEFAULT_PATCH_RADIUS, MAX_WRENCHES, Torsion, Wrench, WrenchError,
    WrenchParams, WrenchSet, push_contact_wrenches, tangent_basis,
};

use crate::math::Real;

/// Force closure and Ferrari–Canny epsilon (0 when not in closure) of a two-contact
/// parallel-jaw grasp with friction coefficient `mu`.
pub fn grasp_closure(
    c1: &Contact,
    c2: &Contact,
    mu: Real,
    params: &WrenchParams,
) -> Result<(bool, Real), WrenchError> {
    let set = WrenchSet::from_contacts(&[*c1, *c2], mu, params)?;
    let closure = force_closure(&set);
    let epsilon = if closure { ferrari_canny_l1(&set) } else { 0.0 };
    Ok((closure, epsilon))
}

/// Force closure only, for the Monte Carlo inner loop: builds the wrenches on the stack and runs
/// the LP, with no allocation.
pub fn grasp_force_closure(
    c1: &Contact,
    c2: &Contact,
    mu: Real,
    params: &WrenchParams,
) -> Result<bool, WrenchError> {
    let mut set = WrenchSet::new();
    set.push_contact(c1, mu, params)?;
    set.push_contact(c2, mu, params)?;
    Ok(force_closure(&set))
}

/// Shared test helpers: a tiny seeded RNG, the scipy fixture, and standard grasps.
#[cfg(test)]
pub(crate) mod testutil {
    use super::wrench::{Contact, Wrench, WrenchParams};
    use crate::math::{Point3, Real, Vector3};

    /// SplitMix64 with Box–Muller normals: enough randomness for property loops.
    pub(crate) struct Rng(u64);

    impl Rng {
        pub(crate) fn new(seed: u64) -> Self {
            Self(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xD1B5_4A32_D192_ED03)
        }

        pub(crate) fn next_u64(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }

        /// Uniform in [0, 1).
        pub(crate) fn uniform(&mut self) -> Real {
            (self.next_u64() >> 11) as Real / (1u64 << 53) as Real
        }

        pub(crate) fn normal(&mut self) -> Real {
            let u = 1.0 - self.uniform();
            let v = self.uniform();
            (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
        }
    }

    pub(crate) fn unit_vector(rng: &mut Rng) -> Vector3 {
        loop {
            let v = Vector3::new(rng.normal(), rng.normal(), rng.normal());
            if v.norm() > 1e-3 {
                return v.normalize();
            }
        }
    }

    /// A random orthogonal 6x6 matrix (Gram–Schmidt on Gaussian rows).
    pub(crate) fn orthogonal6(rng: &mut Rng) -> [[Real; 6]; 6] {
        let mut q = [[0.0; 6]; 6];
        let mut k = 0;
        while k < 6 {
            let mut v: [Real; 6] = std::array::from_fn(|_| rng.normal());
            for row in &q[..k] {
                let d: Real = (0..6).map(|t| v[t] * row[t]).sum();
                for t in 0..6 {
                    v[t] -= d * row[t];
                }
            }
            let n = v.iter().map(|x| x * x).sum::<Real>().sqrt();
            if n > 1e-3 {
                q[k] = v.map(|x| x / n);
                k += 1;
            }
        }
        q
    }

    pub(crate) fn rotate_wrenches(q: &[[Real; 6]; 6], w: &[Wrench]) -> Vec<Wrench> {
        w.iter().map(|x| std::array::from_fn(|i| (0..6).map(|t| q[i][t] * x[t]).sum())).collect()
    }

    /// Jaw contacts at (+-a, 0, 0) on a box centred on the origin, normals pointing inward and
    /// tilted by `tilt` radians from the grasp axis (about z, in opposite senses), with the
    /// default model and torque scaling 0.05 m.
    pub(crate) fn box_grasp(a: Real, tilt: Real) -> ([Contact; 2], WrenchParams) {
        let (s, c) = tilt.sin_cos();
        let contacts = [
            Contact::new(Point3::new(a, 0.0, 0.0), Vector3::new(-c, s, 0.0)),
            Contact::new(Point3::new(-a, 0.0, 0.0), Vector3::new(c, s, 0.0)),
        ];
        (contacts, WrenchParams::new(Point3::origin(), 0.05))
    }

    /// The contact geometry behind a fixture set built from friction cones.
    pub(crate) struct Geometry {
        pub(crate) contacts: Vec<Contact>,
        pub(crate) mu: Real,
        pub(crate) center_of_mass: Point3,
        pub(crate) torque_scaling: Real,
        pub(crate) gamma: Real,
        pub(crate) soft: bool,
        pub(crate) cone_facets: usize,
    }

    pub(crate) struct FixtureSet {
        pub(crate) index: usize,
        pub(crate) kind: String,
        pub(crate) offset: usize,
        pub(crate) count: usize,
        /// scipy's answer: origin strictly inside the hull.
        pub(crate) closure: bool,
        /// scipy's epsilon (min over facets of -offset) when in closure.
        pub(crate) epsilon: Real,
        pub(crate) contacts: Option<Geometry>,
    }

    /// `fixtures/closure/wrench_sets.json` (header) and `.bin` (little-endian f64 wrenches).
    pub(crate) struct Fixture {
        pub(crate) sets: Vec<FixtureSet>,
        wrenches: Vec<Wrench>,
    }

    impl Fixture {
        pub(crate) fn load() -> Self {
            let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/closure");
            let header: serde_json::Value =
                serde_json::from_slice(&std::fs::read(format!("{dir}/wrench_sets.json")).unwrap())
                    .unwrap();
            assert_eq!(header["version"], 1);
            let bytes =
                std::fs::read(format!("{dir}/{}", header["binary"].as_str().unwrap())).unwrap();
            assert_eq!(bytes.len() % 48, 0);
            let wrenches: Vec<Wrench> = bytes
                .chunks_exact(48)
                .map(|c| {
                    std::array::from_fn(|k| {
                        Real::from_le_bytes(c[8 * k..8 * k + 8].try_into().unwrap())
                    })
                })
                .collect();
            let f = |v: &serde_json::Value| v.as_f64().unwrap();
            let point = |v: &serde_json::Value| Point3::new(f(&v[0]), f(&v[1]), f(&v[2]));
            let vector = |v: &serde_json::Value| Vector3::new(f(&v[0]), f(&v[1]), f(&v[2]));
            let sets = header["sets"]
                .as_array()
                .unwrap()
                .iter()
                .enumerate()
                .map(|(index, s)| FixtureSet {
                    index,
                    kind: s["kind"].as_str().unwrap().to_owned(),
                    offset: s["offset"].as_u64().unwrap() as usize,
                    count: s["count"].as_u64().unwrap() as usize,
                    closure: s["closure"].as_bool().unwrap(),
                    epsilon: f(&s["epsilon"]),
                    contacts: s.get("contacts").map(|c| Geometry {
                        contacts: c["points"]
                            .as_array()
                            .unwrap()
                            .iter()
                            .zip(c["normals"].as_array().unwrap())
                            .map(|(p, n)| Contact::new(point(p), vector(n)))
                            .collect(),
                        mu: f(&c["mu"]),
                        center_of_mass: point(&c["com"]),
                        torque_scaling: f(&c["rho"]),
                        gamma: f(&c["gamma"]),
                        soft: c["soft"].as_bool().unwrap(),
                        cone_facets: c["cone_facets"].as_u64().unwrap() as usize,
                    }),
                })
                .collect::<Vec<_>>();
            for s in &sets {
                assert!(s.offset + s.count <= wrenches.len());
            }
            Self { sets, wrenches }
        }

        pub(crate) fn wrenches(&self, set: &FixtureSet) -> &[Wrench] {
            &self.wrenches[set.offset..set.offset + set.count]
        }
    }

    #[test]
    fn rng_is_deterministic_and_roughly_standard() {
        let mut a = Rng::new(3);
        let mut b = Rng::new(3);
        let xs: Vec<Real> = (0..20000).map(|_| a.normal()).collect();
        assert!(xs.iter().zip((0..20000).map(|_| b.normal())).all(|(x, y)| *x == y));
        let mean = xs.iter().sum::<Real>() / xs.len() as Real;
        let var = xs.iter().map(|x| (x - mean) * (x - mean)).sum::<Real>() / xs.len() as Real;
        assert!(mean.abs() < 0.03 && (var - 1.0).abs() < 0.05, "{mean} {var}");
    }
}

#[cfg(test)]
mod tests {
    use super::testutil::box_grasp;
    use super::*;

    #[test]
    fn grasp_closure_reports_closure_and_epsilon_together() {
        let (c, params) = box_grasp(0.03, 0.0);
        let (closure, eps) = grasp_closure(&c[0], &c[1], 0.5, &params).unwrap();
        assert!(closure && eps > 0.0);
        assert_eq!(grasp_force_closure(&c[0], &c[1], 0.5, &params), Ok(true));
        let set = WrenchSet::from_contacts(&c, 0.5, &params).unwrap();
        assert_eq!(eps, ferrari_canny_l1(&set));
        let (t, params) = box_grasp(0.03, 1.0);
        assert_eq!(grasp_closure(&t[0], &t[1], 0.5, &params), Ok((false, 0.0)));
        assert_eq!(
            grasp_closure(&t[0], &t[1], -1.0, &params),
            Err(WrenchError::Friction { mu: -1.0 })
        );
    }
}

//! Force closure: is the origin strictly inside the convex hull of a wrench set in R^6?
//!
//! This is the test of DESIGN 2.4, run 125,000 times per object (250 grasps x 500 samples), so it
//! is a small exact linear program that allocates nothing for up to [`MAX_WRENCHES`] wrenches.
//!
//! # Method: ray shooting from the centroid (Liu 1999, "Qualitative test and force optimization of
//! 3-D frictional form-closure grasps using linear programming")
//!
//! Let `c` be the centroid of the wrenches `g_i` and `h_i = g_i - c`. If the `g_i` span R^6
//! affinely, `c` is an interior point of the hull `H`, and the origin is interior iff the ray from
//! `c` through the origin leaves `H` beyond the origin. Along the unit direction `u = -c / |c|` the
//! ray leaves `H` at distance `R = 1 / gamma`, where `gamma` is the value of the LP
//!
//! ```text
//!     maximise u . a   subject to   h_i . a <= 1   for every i      (a in R^6, free)
//! ```
//!
//! (its feasible set is the polar of `H - c`, and its value is the gauge of `H - c` at `u`). The
//! LP has 6 free variables and `m` inequalities, and `a = 0` is feasible, so no phase-1 problem is
//! needed: a first pass pivots the 6 free variables into the basis (largest reduced cost first,
//! each moved in its improving direction) and drops their rows, which finds a vertex of the polar;
//! then the simplex method runs on a dense `(m - 6) x 6` tableau. For realistic two-contact sets
//! that is about 7 pivots in all, about 1.4 us on the 2-core VM we benchmark on.
//! A free variable that no row blocks means the polar is unbounded, which happens exactly when the
//! `h_i` do not span R^6 (they sum to zero), i.e. the hull is flat: not in closure. This is what
//! rejects friction-free and hard-finger two-contact grasps, whose wrenches span 4 and 5
//! dimensions.
//!
//! # Tolerance
//!
//! The wrenches are divided by their largest absolute component `s` first. The answer is "in
//! closure" iff the ray margin `R - |c|` exceeds [`CLOSURE_TOL`] `* s`. The ray margin is never
//! smaller than the true distance from the origin to the hull boundary (and the exit point lies on
//! the far side of the boundary when the origin is outside), so the answer is exact whenever the
//! origin is more than `CLOSURE_TOL * s` from the boundary; within that band, and for sets that are
//! flat to within about `1e-11 * s`, it says "not in closure". The simplex objective only grows,
//! so the solve stops as soon as it proves `R - |c| <= CLOSURE_TOL * s`.
//!
//! Degenerate vertices are the rule for friction-cone wrenches (the edges of one cone lie on a
//! plane), so the pivoting uses a Harris ratio test and switches from Dantzig's rule to Bland's
//! after a run of degenerate pivots; a pivot cap (never reached in the tests) answers "not in
//! closure" rather than loop.

use super::wrench::{MAX_WRENCHES, Wrench};
use crate::math::Real;

/// Closure needs the origin farther than this from the hull boundary, relative to the largest
/// absolute wrench component.
pub const CLOSURE_TOL: Real = 1e-9;

/// Tableau entries at or below this (in units of the scaled wrenches) are treated as zero when
/// choosing pivots; it is also the flatness below which a set is rank-deficient.
const PIVOT_TOL: Real = 1e-11;
/// Reduced costs at or below this count as non-improving.
const COST_TOL: Real = 1e-12;
/// Primal infeasibility allowed by the Harris ratio test (clamped away after each pivot).
const HARRIS_TOL: Real = 1e-12;
/// A pivot moving less than this is degenerate.
const DEGENERATE_STEP: Real = 1e-14;
/// Consecutive degenerate pivots after which Bland's rule takes over, so the method terminates.
const DEGENERATE_RUN: u32 = 6;
/// Pivots after which the solve gives up and answers "not in closure".
const MAX_PIVOTS: u32 = 1000;

/// Whether the origin lies strictly inside the convex hull of `wrenches` (see the module docs for
/// the method and tolerance). Fewer than 7 wrenches, or any non-finite component, is never in
/// closure. Allocates only for more than [`MAX_WRENCHES`] wrenches.
pub fn force_closure(wrenches: &[Wrench]) -> bool {
    let m = wrenches.len();
    if m < 7 {
        return false;
    }
    // Two soft contacts with up to 10 facets fit the small buffer, whose zeroing is then cheap.
    if m <= SMALL {
        solve_on_stack::<SMALL>(wrenches)
    } else if m <= MAX_WRENCHES {
        solve_on_stack::<MAX_WRENCHES>(wrenches)
    } else {
        let mut rows = vec![[0.0; 8]; m];
        let mut labels = vec![0u32; m];
        solve(wrenches, &mut rows, &mut labels)
    }
}

const SMALL: usize = 24;

fn solve_on_stack<const N: usize>(wrenches: &[Wrench]) -> bool {
    let m = wrenches.len();
    let mut rows = [[0.0; 8]; N];
    let mut labels = [0u32; N];
    solve(wrenches, &mut rows[..m], &mut labels[..m])
}

/// The dense tableau `x_B = beta - T x_N` of the polar LP, with the objective `z = z0 + d . x_N`.
///
/// Row `i` is `[T_i0 .. T_i5, beta_i, 0]` (8 lanes so a pivot is one vector loop); `obj` is
/// `[d_0 .. d_5, -z0, 0]`, stored negated in lane 6 so the same update applies. Labels name the
/// variables: `0..6` are the free `a_j`, `6 + i` is the slack of wrench `i`.
struct Tableau<'a> {
    rows: &'a mut [[Real; 8]],
    labels: &'a mut [u32],
    active: usize,
    obj: [Real; 8],
    cols: [u32; 6],
    bland: bool,
}

impl Tableau<'_> {
    fn z(&self) -> Real {
        -self.obj[6]
    }

    /// The leaving row when column `j` moves in direction `sign`, or `None` if nothing blocks it.
    ///
    /// Both passes are written as selects rather than branches: which rows qualify is data
    /// dependent, and mispredicted branches used to cost more than the divisions.
    fn ratio_test(&self, j: usize, sign: Real) -> Option<usize> {
        let rows = &self.rows[..self.active];
        // The Harris bound: theta_max = min (beta_i + HARRIS_TOL) / a_i over the blocking rows.
        let mut theta_max = Real::INFINITY;
        for row in rows {
            let a = sign * row[j];
            let theta = if a > PIVOT_TOL { (row[6] + HARRIS_TOL) / a } else { Real::INFINITY };
            theta_max = if theta < theta_max { theta } else { theta_max };
        }
        if theta_max == Real::INFINITY {
            return None;
        }
        // Among the rows within the bound take the largest pivot (Dantzig mode) or the smallest
        // label (Bland mode). The row attaining theta_max always qualifies.
        let mut best = 0;
        if self.bland {
            let mut best_label = u32::MAX;
            for (i, row) in rows.iter().enumerate() {
                let a = sign * row[j];
                let label = if a > PIVOT_TOL && row[6] <= theta_max * a {
                    self.labels[i]
                } else {
                    u32::MAX
                };
                if label < best_label {
                    best_label = label;
                    best = i;
                }
            }
        } else {
            let mut best_a = 0.0;
            for (i, row) in rows.iter().enumerate() {
                let a = sign * row[j];
                let key = if a > PIVOT_TOL && row[6] <= theta_max * a { a } else { 0.0 };
                if key > best_a {
                    best_a = key;
                    best = i;
                }
            }
        }
        Some(best)
    }

    /// Exchanges the basic variable of row `r` with the nonbasic variable of column `j`.
    fn pivot(&mut self, r: usize, j: usize) {
        let inv = 1.0 / self.rows[r][j];
        let mut pivot_row = self.rows[r];
        // Lane 6 becomes the entering variable's value, negative for a free variable moved down.
        for x in pivot_row.iter_mut() {
            *x *= inv;
        }
        pivot_row[j] = inv;
        // Each row is updated as whole lanes first and its column-j entry fixed afterwards: writing
        // the scalar before the vector loads would stall store forwarding. Row r is overwritten.
        for row in self.rows[..self.active].iter_mut() {
            let f = row[j];
            if f != 0.0 {
                for (x, p) in row.iter_mut().zip(pivot_row.iter()) {
                    *x -= f * p;
                }
                row[j] = -f * inv;
                row[6] = row[6].max(0.0);
            }
        }
        self.rows[r] = pivot_row;
        let f = self.obj[j];
        for (x, p) in self.obj.iter_mut().zip(pivot_row.iter()) {
            *x -= f * p;
        }
        self.obj[j] = -f * inv;
        std::mem::swap(&mut self.labels[r], &mut self.cols[j]);
    }

    /// Removes row `r` (its basic variable is free, so it never leaves and is not needed).
    fn drop_row(&mut self, r: usize) {
        self.active -= 1;
        self.rows.swap(r, self.active);
        self.labels.swap(r, self.active);
    }

    /// The entering column of the simplex method, or `None` at optimality.
    fn entering(&self) -> Option<usize> {
        let mut best: Option<usize> = None;
        for j in 0..6 {
            let d = self.obj[j];
            if d <= COST_TOL {
                continue;
            }
            let better = match best {
                None => true,
                Some(b) if self.bland => self.cols[j] < self.cols[b],
                Some(b) => d > self.obj[b],
            };
            if better {
                best = Some(j);
            }
        }
        best
    }
}

fn solve(g: &[Wrench], rows: &mut [[Real; 8]], labels: &mut [u32]) -> bool {
    let m = g.len();
    let mut centroid = [0.0; 6];
    let mut largest = [0.0; 6];
    for w in g {
        for k in 0..6 {
            centroid[k] += w[k];
            let a = w[k].abs();
            largest[k] = if a > largest[k] { a } else { largest[k] };
        }
    }
    let scale = largest.iter().fold(0.0, |s: Real, &a| if a > s { a } else { s });
    // The comparisons skip NaN, so finiteness is checked on the sums.
    if !(scale > 0.0 && scale.is_finite() && centroid.iter().all(|x| x.is_finite())) {
        return false;
    }
    let inv_m = 1.0 / m as Real;
    let inv_s = 1.0 / scale;
    for c in centroid.iter_mut() {
        *c *= inv_m;
    }
    for (i, (w, row)) in g.iter().zip(rows.iter_mut()).enumerate() {
        for k in 0..6 {
            row[k] = (w[k] - centroid[k]) * inv_s;
        }
        row[6] = 1.0;
        row[7] = 0.0;
        labels[i] = 6 + i as u32;
    }
    // The origin, seen from the centroid in scaled units, and the unit ray direction towards it.
    let q: [Real; 6] = std::array::from_fn(|k| -centroid[k] * inv_s);
    let nq = q.iter().map(|x| x * x).sum::<Real>().sqrt();
    let mut obj = [0.0; 8];
    if nq > 0.0 {
        for k in 0..6 {
            obj[k] = q[k] / nq;
        }
    } else {
        obj[0] = 1.0;
    }
    // Not in closure as soon as the gauge z = 1 / R reaches this.
    let z_stop = 1.0 / (nq + CLOSURE_TOL);
    let mut t = Tableau { rows, labels, active: m, obj, cols: [0, 1, 2, 3, 4, 5], bland: false };

    // Pass 1: pivot each free variable into the basis, moving it in its improving direction.
    // The free column with the largest reduced cost goes first, so this pass already climbs.
    for _ in 0..6 {
        let mut j = 6;
        let mut best = -1.0;
        for k in 0..6 {
            if t.cols[k] < 6 && t.obj[k].abs() > best {
                best = t.obj[k].abs();
                j = k;
            }
        }
        let sign = if t.obj[j] < 0.0 { -1.0 } else { 1.0 };
        let Some(r) = t.ratio_test(j, sign) else {
            return false; // the polar is unbounded: the wrenches do not span R^6
        };
        t.pivot(r, j);
        t.drop_row(r);
    }

    // Pass 2: the simplex method over the slacks.
    let mut degenerate_run = 0;
    for _ in 0..MAX_PIVOTS {
        if t.z() >= z_stop {
            return false;
        }
        let Some(j) = t.entering() else {
            return true; // optimal with z < z_stop
        };
        let Some(r) = t.ratio_test(j, 1.0) else {
            return false; // unbounded (numerically flat set)
        };
        let step = t.rows[r][6] / t.rows[r][j];
        if step <= DEGENERATE_STEP {
            degenerate_run += 1;
            if degenerate_run >= DEGENERATE_RUN {
                t.bland = true;
            }
        } else {
            degenerate_run = 0;
        }
        t.pivot(r, j);
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Point3, Vector3};
    use crate::quality::testutil::{
        Fixture, Rng, box_grasp, orthogonal6, rotate_wrenches, unit_vector,
    };
    use crate::quality::wrench::{Contact, Torsion, WrenchParams, WrenchSet};

    fn cross_polytope(shift: [Real; 6]) -> Vec<Wrench> {
        let mut out = Vec::new();
        for k in 0..6 {
            for s in [1.0, -1.0] {
                let mut w = shift;
                w[k] += s;
                out.push(w);
            }
        }
        out
    }

    #[test]
    fn agrees_with_scipy_on_every_fixture_set() {
        let fixture = Fixture::load();
        let mut disagreements = Vec::new();
        let (mut inside, mut outside) = (0, 0);
        for set in &fixture.sets {
            let got = force_closure(fixture.wrenches(set));
            if got != set.closure {
                disagreements.push((set.index, set.kind.clone(), set.closure));
            }
            if set.closure { inside += 1 } else { outside += 1 }
        }
        assert!(
            disagreements.is_empty(),
            "{} disagreements: {disagreements:?}",
            disagreements.len()
        );
        assert!(
            fixture.sets.len() >= 1000 && inside >= 300 && outside >= 300,
            "{inside} in, {outside} out"
        );
    }

    #[test]
    fn cross_polytope_contains_points_up_to_its_boundary() {
        assert!(force_closure(&cross_polytope([0.0; 6])));
        // The origin at L1 distance 0.9 (twice), 1, 1.2 and 1.1 from the centre: inside, on the
        // boundary, outside.
        assert!(force_closure(&cross_polytope([0.9, 0.0, 0.0, 0.0, 0.0, 0.0])));
        assert!(force_closure(&cross_polytope([0.15; 6])));
        assert!(!force_closure(&cross_polytope([1.0 / 6.0; 6])));
        assert!(!force_closure(&cross_polytope([-0.2; 6])));
        assert!(!force_closure(&cross_polytope([0.0, 0.0, 0.0, 1.1, 0.0, 0.0])));
        // Shrinking the polytope to a sliver of width 1e-6 keeps the origin inside; squashing one
        // axis to zero makes the hull flat.
        let mut thin = cross_polytope([0.0; 6]);
        thin[4][2] = 1e-6;
        thin[5][2] = -1e-6;
        assert!(force_closure(&thin));
        thin[4][2] = 0.0;
        thin[5][2] = 0.0;
        assert!(!force_closure(&thin));
    }

    #[test]
    fn simplex_contains_its_centroid_but_not_a_vertex() {
        let mut simplex: Vec<Wrench> =
            (0..6).map(|k| std::array::from_fn(|i| if i == k { 1.0 } else { 0.0 })).collect();
        simplex.push([-1.0; 6]);
        assert!(force_closure(&simplex));
        let vertex = simplex[3];
        let shifted: Vec<Wrench> =
            simplex.iter().map(|w| std::array::from_fn(|k| w[k] - vertex[k])).collect();
        assert!(!force_closure(&shifted));
    }

    #[test]
    fn too_few_or_non_finite_wrenches_are_not_in_closure() {
        assert!(!force_closure(&[]));
        let six: Vec<Wrench> = cross_polytope([0.0; 6])[..6].to_vec();
        assert!(!force_closure(&six));
        let mut nan = cross_polytope([0.0; 6]);
        nan[3][1] = Real::NAN;
        assert!(!force_closure(&nan));
        nan[3][1] = Real::INFINITY;
        assert!(!force_closure(&nan));
        assert!(!force_closure(&[[0.0; 6]; 20]));
    }

    #[test]
    fn large_sets_take_the_heap_path() {
        let mut rng = Rng::new(7);
        let mut cloud: Vec<Wrench> =
            (0..200).map(|_| std::array::from_fn(|_| rng.normal())).collect();
        assert!(force_closure(&cloud));
        for w in cloud.iter_mut() {
            w[2] += 10.0;
        }
        assert!(!force_closure(&cloud));
    }

    #[test]
    fn centred_antipodal_box_grasp_is_in_closure() {
        let (contacts, params) = box_grasp(0.03, 0.0);
        let set = WrenchSet::from_contacts(&contacts, 0.5, &params).unwrap();
        assert_eq!(set.len(), 20);
        assert!(force_closure(&set));
        // Off-centre along the jaw faces and with the centre of mass elsewhere it still is.
        let shifted = [
            Contact::new(contacts[0].point + Vector3::new(0.0, 0.01, -0.02), contacts[0].normal),
            Contact::new(contacts[1].point + Vector3::new(0.0, 0.01, -0.02), contacts[1].normal),
        ];
        let far = WrenchParams { center_of_mass: Point3::new(0.01, -0.02, 0.005), ..params };
        assert!(force_closure(&WrenchSet::from_contacts(&shifted, 0.5, &far).unwrap()));
        // Hard fingers cannot resist torsion about the grasp axis.
        let hard = WrenchParams { torsion: Torsion::None, ..params };
        assert!(!force_closure(&WrenchSet::from_contacts(&contacts, 0.5, &hard).unwrap()));
    }

    #[test]
    fn grasp_axis_outside_the_friction_cones_is_not_in_closure() {
        // Normals tilted 60 degrees from the grasp axis, with mu = 0.5 (cone half-angle 26.6), both
        // in the xy plane: the torsional moments about the normals then cannot balance a squeeze
        // off the axis either (see the wrench module on torsion).
        for tilt_deg in [30.0_f64, 45.0, 60.0, 80.0] {
            let (contacts, params) = box_grasp(0.03, tilt_deg.to_radians());
            let set = WrenchSet::from_contacts(&contacts, 0.5, &params).unwrap();
            assert!(!force_closure(&set), "tilt {tilt_deg}");
        }
        // Inside the cone it is in closure (the polyhedral cone's inscribed half-angle is 24.8).
        for tilt_deg in [0.0_f64, 10.0, 20.0] {
            let (contacts, params) = box_grasp(0.03, tilt_deg.to_radians());
            let set = WrenchSet::from_contacts(&contacts, 0.5, &params).unwrap();
            assert!(force_closure(&set), "tilt {tilt_deg}");
        }
    }

    #[test]
    fn frictionless_two_contact_grasps_are_never_in_closure() {
        let mut rng = Rng::new(11);
        for trial in 0..2000 {
            let p1 = Point3::new(rng.normal(), rng.normal(), rng.normal()) * 0.05;
            let p2 = if trial % 2 == 0 {
                Point3::from(-p1.coords)
            } else {
                Point3::new(rng.normal(), rng.normal(), rng.normal()) * 0.05
            };
            let axis = (p2 - p1).normalize();
            let (n1, n2) = if trial % 3 == 0 {
                (axis, -axis)
            } else {
                (unit_vector(&mut rng), unit_vector(&mut rng))
            };
            let mut params = WrenchParams::new(
                Point3::new(rng.normal(), rng.normal(), rng.normal()) * 0.01,
                0.05,
            );
            params.torsion = match trial % 3 {
                0 => Torsion::Fixed(0.003),
                1 => Torsion::None,
                _ => Torsion::UniformPatch { radius: 0.005 },
            };
            let set = WrenchSet::from_contacts(
                &[Contact::new(p1, n1), Contact::new(p2, n2)],
                0.0,
                &params,
            )
            .unwrap();
            assert!(!force_closure(&set), "trial {trial}");
        }
    }

    #[test]
    fn closure_is_invariant_under_orthogonal_maps_permutations_and_positive_scaling() {
        // A rigid motion of contacts and centre of mass maps every wrench by diag(R, R) when the
        // cone edges move with it; any orthogonal map of R^6 keeps the hull's shape, and positive
        // rescaling of individual wrenches keeps the cone they generate.
        let fixture = Fixture::load();
        let mut rng = Rng::new(5);
        for set in fixture.sets.iter().filter(|s| s.index % 3 == 0) {
            let w = fixture.wrenches(set);
            let q = orthogonal6(&mut rng);
            let mut moved = rotate_wrenches(&q, w);
            assert_eq!(force_closure(&moved), set.closure, "set {} rotated", set.index);
            moved.reverse();
            for x in moved.iter_mut() {
                let s = 0.5 + rng.uniform();
                for v in x.iter_mut() {
                    *v *= s;
                }
            }
            assert_eq!(
                force_closure(&moved),
                set.closure,
                "set {} permuted and rescaled",
                set.index
            );
        }
    }

    #[test]
    fn closure_is_invariant_under_a_shared_rigid_motion_of_the_grasp() {
        // The tangent basis depends on the normal alone, so a rotation turns each discretised cone
        // about its normal. Every such cone lies between the circular cones of half-angles
        // atan(mu cos(pi/l)) and atan(mu), so a grasp in closure with mu cos(pi/l) is in closure
        // after any motion, and one not in closure with mu / cos(pi/l) stays out.
        let mut rng = Rng::new(13);
        let (mut decided_in, mut decided_out) = (0, 0);
        for trial in 0..1500 {
            let half = 0.01 + 0.05 * rng.uniform();
            let tilt = rng.uniform() * 0.9;
            let p1 = Point3::new(half, 0.02 * rng.normal(), 0.02 * rng.normal());
            let p2 = Point3::new(-half, 0.02 * rng.normal(), 0.02 * rng.normal());
            let axis = (p2 - p1).normalize();
            let n1 = (axis + unit_vector(&mut rng) * tilt).normalize();
            let n2 = (-axis + unit_vector(&mut rng) * tilt).normalize();
            let com = Point3::new(rng.normal(), rng.normal(), rng.normal()) * 0.01;
            let mu = 0.1 + 0.8 * rng.uniform();
            let params = WrenchParams::new(com, 0.08);
            let contacts = [Contact::new(p1, n1), Contact::new(p2, n2)];
            let shrink = (std::f64::consts::PI / params.cone_facets as Real).cos();
            let closure_at = |mu: Real, contacts: &[Contact], params: &WrenchParams| {
                force_closure(&WrenchSet::from_contacts(contacts, mu, params).unwrap())
            };
            let surely_in = closure_at(mu * shrink, &contacts, &params);
            let surely_out = !closure_at(mu / shrink, &contacts, &params);
            // Translations leave the tangent bases alone: the answer may not change at all.
            let base = closure_at(mu, &contacts, &params);
            let shift = Vector3::new(rng.normal(), rng.normal(), rng.normal());
            let translated = [Contact::new(p1 + shift, n1), Contact::new(p2 + shift, n2)];
            let t_params = WrenchParams { center_of_mass: com + shift, ..params };
            assert_eq!(closure_at(mu, &translated, &t_params), base, "trial {trial} translated");
            let motion =
                crate::math::Isometry3::new(shift, unit_vector(&mut rng) * (rng.uniform() * 3.0));
            let moved: Vec<Contact> = contacts
                .iter()
                .map(|c| Contact::new(motion * c.point, motion * c.normal))
                .collect();
            let m_params = WrenchParams { center_of_mass: motion * com, ..params };
            let after = closure_at(mu, &moved, &m_params);
            if surely_in {
                decided_in += 1;
                assert!(after && base, "trial {trial}: in closure before the motion, not after");
            }
            if surely_out {
                decided_out += 1;
                assert!(
                    !after && !base,
                    "trial {trial}: out of closure before the motion, in after"
                );
            }
        }
        assert!(decided_in > 300 && decided_out > 300, "{decided_in} in, {decided_out} out");
    }
}

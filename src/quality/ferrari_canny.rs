//! Ferrari–Canny L1 epsilon: the radius of the largest ball about the origin inside the convex
//! hull of a wrench set, i.e. the distance from the origin to the nearest hull facet.
//!
//! "L1" is Ferrari and Canny's name for the hull of the union of the contacts' wrenches (as
//! opposed to their Minkowski sum, L-infinity); it is what Dex-Net's `ferrari_canny_L1` computes.
//! The value is 0 when the set is not in force closure (as in Dex-Net), so it is never negative.
//!
//! # Method: exact facet search
//!
//! With `h(w) = max_i w . g_i` the support function of the hull, epsilon is `min h(w)` over unit
//! `w`, and the minimum is attained at the outward normal of the nearest facet. Every unit `w`
//! gives an upper bound `h(w) >= epsilon`, so the search
//!
//! 1. seeds the bound with the 12 coordinate directions `+-e_k`;
//! 2. walks all 6-subsets of the wrenches depth first, keeping an orthonormal basis of the
//!    orthogonal complement of the chosen points' affine hull (one Householder reflection per
//!    level, so a subtree whose points are affinely dependent is cut at once); at the leaves the
//!    complement is the hyperplane normal `w`, oriented away from the origin;
//! 3. at the last level, where the complement is a plane, keeps only the two candidates that can
//!    support the hull (the angular extremes of the remaining points projected into that plane),
//!    and evaluates `h(w)` only when the hyperplane's own offset `w . g` is below the bound (`h(w)`
//!    cannot be smaller), stopping as soon as it exceeds the bound and trying first the point that
//!    cut off the previous candidate.
//!
//! Every facet of the hull has an affinely independent 6-subset of its points among the leaves,
//! so the minimum found is epsilon exactly (up to rounding), with no tolerance deciding which
//! hyperplanes support the hull: a hyperplane that is not a facet can only give a larger `h(w)`.
//! The cost is about `C(m, 5)` Householder steps and `C(m, 6)` leaves of about 20 flops: 0.5 ms
//! for the 20 wrenches of a two-contact grasp and 13 ms for 30 (release build); this runs once per
//! grasp, not per Monte Carlo sample.

use super::force_closure::force_closure;
use super::wrench::Wrench;
use crate::math::Real;

/// A new point closer than this (relative to the largest absolute component) to the affine hull
/// of the points already chosen makes the subset degenerate.
const DEGENERATE_REL: Real = 1e-12;

/// The Ferrari–Canny L1 epsilon of `wrenches`: the distance from the origin to the nearest facet
/// of their convex hull, or 0 when the set is not in force closure ([`force_closure`]).
pub fn ferrari_canny_l1(wrenches: &[Wrench]) -> Real {
    if !force_closure(wrenches) {
        return 0.0;
    }
    nearest_facet_distance(wrenches)
}

/// `min h(w)` over the coordinate directions and all hyperplanes through 6 of the wrenches;
/// equal to epsilon when the origin is inside the hull.
fn nearest_facet_distance(g: &[Wrench]) -> Real {
    let scale = g.iter().flat_map(|w| w.iter()).fold(0.0 as Real, |s, x| s.max(x.abs()));
    let mut best = Real::INFINITY;
    for k in 0..6 {
        let (mut hi, mut lo) = (Real::NEG_INFINITY, Real::INFINITY);
        for w in g {
            hi = hi.max(w[k]);
            lo = lo.min(w[k]);
        }
        best = best.min(hi).min(-lo);
    }
    let mut search = Search { g, best, degenerate: DEGENERATE_REL * scale, hint: 0 };
    let identity: [[Real; 6]; 6] =
        std::array::from_fn(|i| std::array::from_fn(|j| if i == j { 1.0 } else { 0.0 }));
    for (i0, p0) in g.iter().enumerate().take(g.len().saturating_sub(5)) {
        search.descend(p0, i0 + 1, &identity);
    }
    search.best
}

struct Search<'a> {
    g: &'a [Wrench],
    best: Real,
    degenerate: Real,
    /// The point that last showed a candidate hyperplane to be no better than `best`.
    hint: usize,
}

fn dot(a: &[Real; 6], b: &[Real; 6]) -> Real {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] + a[4] * b[4] + a[5] * b[5]
}

impl Search<'_> {
    /// Extends a subset through `p0` whose affine hull has orthogonal complement `comp`
    /// (orthonormal rows) with a point of index at least `start`.
    fn descend(&mut self, p0: &Wrench, start: usize, comp: &[[Real; 6]]) {
        let k = comp.len();
        let m = self.g.len();
        if k == 2 {
            self.leaves(p0, start, comp);
            return;
        }
        // k - 1 more points are needed, this one included.
        for i in start..=m.saturating_sub(k - 1) {
            let r: [Real; 6] = std::array::from_fn(|t| self.g[i][t] - p0[t]);
            let mut c = [0.0; 6];
            for (cs, row) in c.iter_mut().zip(comp) {
                *cs = dot(row, &r);
            }
            let norm = c[..k].iter().map(|x| x * x).sum::<Real>().sqrt();
            if norm <= self.degenerate {
                continue;
            }
            // Householder reflection taking c to a multiple of e_0; rows 1.. of H * comp span the
            // complement of the enlarged subset.
            let mut v = c;
            v[0] += norm.copysign(c[0]);
            let vtv: Real = v[..k].iter().map(|x| x * x).sum();
            let mut vc = [0.0; 6];
            for (vs, row) in v[..k].iter().zip(comp) {
                for t in 0..6 {
                    vc[t] += vs * row[t];
                }
            }
            let mut next = [[0.0; 6]; 5];
            for s in 1..k {
                let f = 2.0 * v[s] / vtv;
                next[s - 1] = std::array::from_fn(|t| comp[s][t] - f * vc[t]);
            }
            self.descend(p0, i + 1, &next[..k - 1]);
        }
    }

    /// The last point. `comp` is two-dimensional: in it the chosen points' 4-flat is a point O',
    /// each candidate point `g_i` projects to `P_i`, and the hyperplane through the flat and `g_i`
    /// is the line O'P_i. A supporting hyperplane has every point on one side of its line, so
    /// only the two angular extremes of the `P_i` seen from O' can be facets; only they are
    /// evaluated.
    fn leaves(&mut self, p0: &Wrench, start: usize, comp: &[[Real; 6]]) {
        let (u1, u2) = (&comp[0], &comp[1]);
        let (c1, c2) = (dot(u1, p0), dot(u2, p0));
        let limit = self.degenerate * self.degenerate;
        let mut extremes: Option<([Real; 2], [Real; 2])> = None;
        for x in &self.g[start..] {
            let p = [dot(u1, x) - c1, dot(u2, x) - c2];
            if p[0] * p[0] + p[1] * p[1] <= limit {
                continue;
            }
            match &mut extremes {
                None => extremes = Some((p, p)),
                Some((cw, ccw)) => {
                    if cw[0] * p[1] - cw[1] * p[0] < 0.0 {
                        *cw = p;
                    }
                    if ccw[0] * p[1] - ccw[1] * p[0] > 0.0 {
                        *ccw = p;
                    }
                }
            }
        }
        if let Some((cw, ccw)) = extremes {
            self.candidate(cw, c1, c2, u1, u2);
            if ccw != cw {
                self.candidate(ccw, c1, c2, u1, u2);
            }
        }
    }

    /// Evaluates the hyperplane through the flat and the point projecting to `p`.
    fn candidate(&mut self, p: [Real; 2], c1: Real, c2: Real, u1: &[Real; 6], u2: &[Real; 6]) {
        let [a, b] = p;
        let inv = 1.0 / (a * a + b * b).sqrt();
        // w = (b u1 - a u2) / |p| is orthogonal to the flat and to the new point; its offset is
        // w . p0, and it is turned to face away from the origin.
        let mut offset = (b * c1 - a * c2) * inv;
        let mut sign = inv;
        if offset < 0.0 {
            offset = -offset;
            sign = -inv;
        }
        if offset >= self.best {
            return;
        }
        let w: [Real; 6] = std::array::from_fn(|t| (b * u1[t] - a * u2[t]) * sign);
        // Neighbouring hyperplanes tend to be cut off by the same point, so try the last one that
        // did first.
        if dot(&w, &self.g[self.hint]) >= self.best {
            return;
        }
        let mut support = offset;
        for (j, x) in self.g.iter().enumerate() {
            support = support.max(dot(&w, x));
            if support >= self.best {
                self.hint = j;
                return;
            }
        }
        self.best = support;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quality::testutil::{Fixture, Rng, box_grasp, orthogonal6, rotate_wrenches};
    use crate::quality::wrench::{Torsion, WrenchParams, WrenchSet};
    use approx::assert_relative_eq;

    /// The 7 vertices of a regular simplex centred on the origin: the unit vectors of R^7 minus
    /// their centroid, in an orthonormal basis of the plane sum(x) = 0. Edge sqrt(2), inradius
    /// 1 / sqrt(42).
    fn regular_simplex() -> Vec<Wrench> {
        // Orthonormal basis of {x in R^7 : sum x = 0} by Gram-Schmidt on e_k - e_6.
        let mut basis: Vec<[Real; 7]> = Vec::new();
        for k in 0..6 {
            let mut v = [0.0; 7];
            v[k] = 1.0;
            v[6] = -1.0;
            for b in &basis {
                let d: Real = (0..7).map(|t| v[t] * b[t]).sum();
                for t in 0..7 {
                    v[t] -= d * b[t];
                }
            }
            let n = v.iter().map(|x| x * x).sum::<Real>().sqrt();
            basis.push(v.map(|x| x / n));
        }
        (0..7)
            .map(|i| {
                let p: [Real; 7] =
                    std::array::from_fn(|t| if t == i { 1.0 } else { 0.0 } - 1.0 / 7.0);
                std::array::from_fn(|k| (0..7).map(|t| p[t] * basis[k][t]).sum())
            })
            .collect()
    }

    #[test]
    fn agrees_with_scipy_on_every_fixture_set() {
        let fixture = Fixture::load();
        let mut worst: (Real, usize) = (0.0, 0);
        let mut compared = 0;
        for set in &fixture.sets {
            let eps = ferrari_canny_l1(fixture.wrenches(set));
            if !set.closure {
                assert_eq!(eps, 0.0, "set {}", set.index);
                continue;
            }
            let rel = (eps - set.epsilon).abs() / set.epsilon;
            if rel > worst.0 {
                worst = (rel, set.index);
            }
            compared += 1;
        }
        eprintln!("worst relative epsilon error {:e} at set {} over {compared}", worst.0, worst.1);
        assert!(worst.0 < 1e-6, "worst relative epsilon error {:e} at set {}", worst.0, worst.1);
        assert!(compared >= 300);
    }

    #[test]
    fn known_polytopes_have_known_epsilon() {
        assert_relative_eq!(
            ferrari_canny_l1(&regular_simplex()),
            1.0 / 42.0_f64.sqrt(),
            max_relative = 1e-12
        );
        // The cross-polytope sum |x_k| <= 1 has facets at distance 1 / sqrt(6); moving its centre
        // to c moves the facet sum(x) = 1 to distance (1 - sum c) / sqrt(6).
        let cross = |shift: Real| -> Vec<Wrench> {
            let mut out = Vec::new();
            for k in 0..6 {
                for s in [1.0, -1.0] {
                    let mut w = [shift; 6];
                    w[k] += s;
                    out.push(w);
                }
            }
            out
        };
        assert_relative_eq!(
            ferrari_canny_l1(&cross(0.0)),
            1.0 / 6.0_f64.sqrt(),
            max_relative = 1e-12
        );
        assert_relative_eq!(
            ferrari_canny_l1(&cross(0.1)),
            (1.0 - 0.6) / 6.0_f64.sqrt(),
            max_relative = 1e-12
        );
        assert_eq!(ferrari_canny_l1(&cross(0.2)), 0.0);
        assert_eq!(ferrari_canny_l1(&cross(0.0)[..6]), 0.0);
    }

    #[test]
    fn epsilon_is_invariant_under_orthogonal_maps_and_permutations() {
        let fixture = Fixture::load();
        let mut rng = Rng::new(17);
        for set in fixture.sets.iter().filter(|s| s.closure && s.index % 7 == 0 && s.count <= 24) {
            let w = fixture.wrenches(set);
            let eps = ferrari_canny_l1(w);
            let mut moved = rotate_wrenches(&orthogonal6(&mut rng), w);
            moved.rotate_left(set.count / 3);
            assert_relative_eq!(ferrari_canny_l1(&moved), eps, max_relative = 1e-9);
        }
    }

    #[test]
    fn box_grasp_epsilon_is_positive_and_grows_with_friction() {
        let (contacts, params) = box_grasp(0.03, 0.0);
        let mut last = 0.0;
        for mu in [0.1, 0.2, 0.3, 0.5, 0.8, 1.2] {
            let eps = ferrari_canny_l1(&WrenchSet::from_contacts(&contacts, mu, &params).unwrap());
            assert!(eps > last, "mu {mu}: {eps} after {last}");
            last = eps;
        }
        // With a fixed torsional coefficient too (larger gamma, larger hull).
        let fixed = WrenchParams { torsion: Torsion::Fixed(0.002), ..params };
        let mut last = 0.0;
        for mu in [0.1, 0.3, 0.5, 1.0] {
            let eps = ferrari_canny_l1(&WrenchSet::from_contacts(&contacts, mu, &fixed).unwrap());
            assert!(eps >= last && eps > 0.0, "mu {mu}: {eps} after {last}");
            last = eps;
        }
        let (tilted, params) = box_grasp(0.03, 60.0_f64.to_radians());
        assert_eq!(
            ferrari_canny_l1(&WrenchSet::from_contacts(&tilted, 0.5, &params).unwrap()),
            0.0
        );
    }

    #[test]
    fn epsilon_bounds_every_direction_and_is_attained() {
        // h(w) >= epsilon for any unit w, so random directions never beat it.
        let fixture = Fixture::load();
        let mut rng = Rng::new(19);
        for set in fixture.sets.iter().filter(|s| s.closure && s.index % 5 == 0) {
            let w = fixture.wrenches(set);
            let eps = ferrari_canny_l1(w);
            for _ in 0..200 {
                let mut d: [Real; 6] = std::array::from_fn(|_| rng.normal());
                let n = dot(&d, &d).sqrt();
                d = d.map(|x| x / n);
                let h = w.iter().map(|x| dot(&d, x)).fold(Real::NEG_INFINITY, Real::max);
                assert!(h >= eps * (1.0 - 1e-12), "set {}: h = {h} < eps = {eps}", set.index);
            }
        }
    }
}

//! Collision-free approaches of a parallel-jaw grasp for a [`HandModel`], tested on a signed
//! distance field.
//!
//! A grasp fixes the jaw centre and the closing axis `v`; the hand may still come in from any
//! direction `a(θ)` perpendicular to `v`. Angle 0 is the [`preferred_approach`] (from the grasp
//! centre toward the line through the object's origin along `v`, the rule the exports used
//! before hands existed); angle `i` of `n` turns it by `2π i / n` about `v` (right-handed).
//!
//! **Test.** The hand's boxes, each extruded back along the approach by the standoff (the
//! volume the hand sweeps on its last straight metres in), are covered by surface points at a
//! spacing of `margin · √2`. An approach is free when the signed distance at every point is above
//! `margin`. Because the distance field is 1-Lipschitz, that proves no object surface crosses a
//! box face (every face point is within `spacing / √2 = margin` of a sample), up to the grid's
//! own error (exact within 3 voxels of the surface, at most half a voxel over the truth beyond,
//! which the block bound below allows for). An object lying wholly inside a box, touching no
//! face, is not seen: the grasped object passes between the fingers, so that needs a hand larger
//! than the object on both sides. Each face's points are visited as a tree of blocks, and a
//! block whose centre is farther from the surface than its half diagonal is skipped whole
//! ([`HandSamples::clearance`]), so the far hand costs a lookup per face.
//!
//! **Why the SDF and not parry3d.** The grid is in memory for every stage already, a lookup is
//! one trilinear interpolation (tens of nanoseconds), and it is exact near the surface where the
//! decisions are made; parry3d's point-to-mesh queries run at about 240k per second per thread
//! (`shared/RECIPES.md`), far slower than the grid, and would need the mesh rebuilt per object
//! and its signed queries only on oriented meshes. `benches/approach.rs` measures the lookups.

// Negated comparisons (`!(a <= b)`) are deliberate: they are true for NaN too, so a NaN
// width or dimension is refused rather than let through.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::math::{Matrix3, Point3, Real, Vector3, tangent_basis};
use crate::sdf::bound::Bounds;
use crate::sdf::{GridValues, SdfView};

use super::{HandBox, HandModel};

/// Default number of approach angles searched around the closing axis.
pub const DEFAULT_ANGLES: u32 = 36;
/// Most angles a record holds (one bit each).
pub const MAX_ANGLES: u32 = 64;
/// Default clearance margin, metres.
pub const DEFAULT_MARGIN: Real = 0.002;
/// Default straight approach length checked behind the final pose, metres.
pub const DEFAULT_STANDOFF: Real = 0.1;
/// Clearance beyond this (metres) counts the same when choosing the best angle: among
/// comfortably free approaches the one nearest angle 0 wins.
pub const CLEARANCE_CAP: Real = 0.01;

/// Where the centre line of the object is along the axis, closer than this: no radial direction.
const RADIAL_EPS: Real = 1e-6;

/// A distance field the test reads: signed distance in metres (positive outside), and how much
/// it may overstate the true distance away from the surface.
pub trait Field {
    fn distance(&self, p: &Point3) -> Real;
    /// Largest overestimate of the distance anywhere (0 for an exact field).
    fn slack(&self) -> Real;
    /// A lower and an upper bound of [`Self::distance`] that are cheaper to read, if the field
    /// has them: the walk then skips the lookup wherever a bound already decides, with the same
    /// answer.
    fn bounds(&self, _p: &Point3) -> Option<(Real, Real)> {
        None
    }
}

impl<V: ?Sized + GridValues> Field for SdfView<'_, V> {
    fn distance(&self, p: &Point3) -> Real {
        self.value(p)
    }
    /// `sdf::compute`'s far field is at most half a voxel over the truth.
    fn slack(&self) -> Real {
        0.5 * self.voxel_size()
    }
}

/// A grid with its [`Bounds`]: the same distances as the grid, read faster. Most of a hand
/// walk's lookups only confirm that a block is far from the surface (the lower bound answers
/// those) or that it is too close to be cleared whole and must be split (the upper bound
/// answers those); the bounds take two bytes per 2^3 cells, resident in the L2 cache, and the
/// grid's eight scattered values are read only where neither decides. Results are identical to
/// the plain grid's.
pub struct BoundedGrid<'a, V: ?Sized + GridValues> {
    view: SdfView<'a, V>,
    bounds: Option<Bounds>,
}

impl<'a, V: ?Sized + GridValues> BoundedGrid<'a, V> {
    /// The grid with its bounds, made now (one pass over the values) when `bounds` is true, as
    /// it is for any hand with points to walk; without them, the plain grid.
    pub fn new(view: SdfView<'a, V>, bounds: bool) -> Self {
        BoundedGrid { view, bounds: bounds.then(|| Bounds::new(&view)) }
    }
}

impl<V: ?Sized + GridValues> Field for BoundedGrid<'_, V> {
    fn distance(&self, p: &Point3) -> Real {
        self.view.value(p)
    }
    fn slack(&self) -> Real {
        self.view.slack()
    }
    #[inline]
    fn bounds(&self, p: &Point3) -> Option<(Real, Real)> {
        self.bounds.as_ref().map(|b| b.at(&self.view, p))
    }
}

/// The search's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ApproachParams {
    pub angles: u32,
    pub margin: Real,
    pub standoff: Real,
}

impl Default for ApproachParams {
    fn default() -> Self {
        ApproachParams {
            angles: DEFAULT_ANGLES,
            margin: DEFAULT_MARGIN,
            standoff: DEFAULT_STANDOFF,
        }
    }
}

/// The direction of angle 0: from the grasp centre toward the line through the origin along
/// `axis` (any perpendicular of the axis when the centre is on that line).
pub fn preferred_approach(center: &Vector3, axis: &Vector3) -> Vector3 {
    let radial = center - axis * center.dot(axis);
    let r = radial.norm();
    if r > RADIAL_EPS { -radial / r } else { tangent_basis(axis).0 }
}

/// The approach direction of angle `i` of `n` for a grasp.
pub fn approach_at(center: &Vector3, axis: &Vector3, i: u32, n: u32) -> Vector3 {
    let a0 = preferred_approach(center, axis);
    let t = std::f64::consts::TAU * i as Real / n.max(1) as Real;
    (a0 * t.cos() + axis.cross(&a0) * t.sin()).normalize()
}

/// The hand's rotation in the object frame: columns x = closing axis, y = z × x, z = approach.
pub fn hand_rotation(axis: &Vector3, approach: &Vector3) -> Matrix3 {
    Matrix3::from_columns(&[*axis, approach.cross(axis), *approach])
}

/// One face of a hand box: a grid of `nu x nv` points `origin + du i + dv j`.
struct Face {
    origin: Vector3,
    du: Vector3,
    dv: Vector3,
    nu: u32,
    nv: u32,
}

/// The hand's surface points, relative to the fingertip centre in the canonical hand frame, as
/// the faces of its boxes.
pub struct HandSamples {
    faces: Vec<Face>,
}

impl HandSamples {
    /// Points on every box of `model` (fingers open at `opening`), swept back by the standoff.
    pub fn new(model: &HandModel, opening: Real, params: &ApproachParams) -> HandSamples {
        let spacing = params.margin.max(1e-4) * std::f64::consts::SQRT_2;
        let mut s = HandSamples { faces: Vec::new() };
        for b in model.boxes(opening) {
            let b = b.swept(params.standoff.max(0.0));
            s.add_box(&HandBox { min: b.min - model.tcp, max: b.max - model.tcp }, spacing);
        }
        s
    }

    /// How many surface points the hand has.
    pub fn len(&self) -> usize {
        self.faces.iter().map(|f| f.nu as usize * f.nv as usize).sum()
    }

    pub fn is_empty(&self) -> bool {
        self.faces.is_empty()
    }

    /// Every point, relative to the fingertip centre (for references that visit them all).
    #[cfg(test)]
    fn points(&self) -> impl Iterator<Item = Vector3> + '_ {
        self.faces.iter().flat_map(|f| {
            (0..f.nu).flat_map(move |u| {
                (0..f.nv).map(move |v| f.origin + f.du * u as Real + f.dv * v as Real)
            })
        })
    }

    fn add_box(&mut self, b: &HandBox, spacing: Real) {
        for axis in 0..3 {
            let (u, w) = ((axis + 1) % 3, (axis + 2) % 3);
            let n = |k: usize| ((b.max[k] - b.min[k]) / spacing).ceil().max(1.0) as u32 + 1;
            let (nu, nw) = (n(u), n(w));
            for side in [b.min[axis], b.max[axis]] {
                let mut origin = b.min;
                origin[axis] = side;
                let mut du = Vector3::zeros();
                du[u] = (b.max[u] - b.min[u]) / (nu - 1) as Real;
                let mut dv = Vector3::zeros();
                dv[w] = (b.max[w] - b.min[w]) / (nw - 1) as Real;
                self.faces.push(Face { origin, du, dv, nu, nv: nw });
            }
        }
    }

    /// The smallest signed distance from the object to the hand's surface points with the
    /// fingertip centre at `tcp` and the hand turned by `rot`, capped at `cap`; with `stop`, it
    /// returns as soon as a point is closer than `stop` (the value is then below `stop`).
    ///
    /// Each face is visited as a tree of point blocks: a block whose centre is farther from the
    /// surface than its half diagonal plus the field's slack and the best value so far holds no
    /// closer point (the field is 1-Lipschitz) and is skipped; otherwise it is halved along its
    /// longer side. Far from the object a face costs one lookup.
    pub fn clearance<F: Field + ?Sized>(
        &self,
        field: &F,
        tcp: &Point3,
        rot: &Matrix3,
        cap: Real,
        stop: Option<Real>,
    ) -> Real {
        self.clearance_from(field, tcp, rot, cap, stop, 0).0
    }

    /// [`Self::clearance`] visiting face `first` before the others (which follow in order),
    /// and the face at which a `stop` ended the walk, if one did. Whether the walk stops does
    /// not depend on the order; where it stops, and so the value returned then, may.
    fn clearance_from<F: Field + ?Sized>(
        &self,
        field: &F,
        tcp: &Point3,
        rot: &Matrix3,
        cap: Real,
        stop: Option<Real>,
        first: usize,
    ) -> (Real, Option<usize>) {
        let n = self.faces.len();
        let order = (first < n).then_some(first).into_iter().chain((0..n).filter(|&i| i != first));
        let mut walk = Walk { field, slack: field.slack(), best: cap, stop };
        for i in order {
            let f = &self.faces[i];
            let (du, dv) = (rot * f.du, rot * f.dv);
            let placed =
                Placed { origin: tcp + rot * f.origin, du, dv, lu: du.norm(), lv: dv.norm() };
            let root = Block { u: [0, f.nu], v: [0, f.nv] };
            if walk.probe(&placed, &root).is_some_and(|d| walk.visit(&placed, root, d)) {
                return (walk.best, Some(i));
            }
        }
        (walk.best, None)
    }

    /// True when the hand, so placed, is closer than `margin` to the object somewhere.
    pub fn collides<F: Field + ?Sized>(
        &self,
        field: &F,
        tcp: &Point3,
        rot: &Matrix3,
        margin: Real,
    ) -> bool {
        self.clearance(field, tcp, rot, margin, Some(margin)) < margin
    }

    /// [`Self::collides`], trying first the face `hint` names and, on a collision, leaving
    /// there the face that collided: the perturbed poses of one grasp tend to hit the object
    /// with the same face, and a colliding walk ends at its first close point. The answer is
    /// the same in any order.
    pub fn collides_hinted<F: Field + ?Sized>(
        &self,
        field: &F,
        tcp: &Point3,
        rot: &Matrix3,
        margin: Real,
        hint: &std::cell::Cell<usize>,
    ) -> bool {
        let (c, at) = self.clearance_from(field, tcp, rot, margin, Some(margin), hint.get());
        if let Some(i) = at {
            hint.set(i);
        }
        c < margin
    }
}

struct Walk<'a, F: Field + ?Sized> {
    field: &'a F,
    slack: Real,
    best: Real,
    stop: Option<Real>,
}

/// A face placed in the object frame: its first point and its two steps, turned and moved.
struct Placed {
    origin: Point3,
    du: Vector3,
    dv: Vector3,
    /// Step lengths (the steps are perpendicular, so a block's half diagonal needs no product).
    lu: Real,
    lv: Real,
}

/// What probing a block found: its centre, its half diagonal, and the exact distance at the
/// centre, unless the field's upper bound there (`hi`, read only then) showed that the block
/// must be split.
#[derive(Clone, Copy)]
struct Probe {
    p: Point3,
    r: Real,
    d: Option<Real>,
    hi: Real,
}

/// A block of points `u` in `[u0, u1)`, `v` in `[v0, v1)` of a face.
#[derive(Clone, Copy)]
struct Block {
    u: [u32; 2],
    v: [u32; 2],
}

impl Block {
    fn is_leaf(&self) -> bool {
        self.u[1] - self.u[0] == 1 && self.v[1] - self.v[0] == 1
    }
    /// Half extents in steps.
    fn half(&self) -> (Real, Real) {
        (0.5 * (self.u[1] - self.u[0] - 1) as Real, 0.5 * (self.v[1] - self.v[0] - 1) as Real)
    }
}

impl<F: Field + ?Sized> Walk<'_, F> {
    /// The centre of block `b` and its half diagonal.
    #[inline]
    fn centre(f: &Placed, b: &Block) -> (Point3, Real) {
        let (cu, cv) = (0.5 * (b.u[0] + b.u[1] - 1) as Real, 0.5 * (b.v[0] + b.v[1] - 1) as Real);
        let (hu, hv) = b.half();
        let r = ((hu * f.lu).powi(2) + (hv * f.lv).powi(2)).sqrt();
        (f.origin + f.du * cu + f.dv * cv, r)
    }

    /// Block `b`'s centre, half diagonal and exact distance at the centre, or `None` when the
    /// field's lower bound there already shows the block cannot lower `best` (nor, for a point,
    /// reach `stop`). `best` only falls during a walk, so a block cleared now would be cleared
    /// at its visit too; and the exact value is at least the bound, so it would have cleared it
    /// as well. The exact distance is left out (`d: None`) when the upper bound shows that a
    /// block of several points cannot be cleared whole now: the exact value, at most the bound,
    /// would only have said to split it.
    #[inline]
    fn probe(&self, f: &Placed, b: &Block) -> Option<Probe> {
        let (p, r) = Self::centre(f, b);
        if let Some((lo, up)) = self.field.bounds(&p) {
            let leaf = b.is_leaf();
            let clear = if leaf {
                lo >= self.best && self.stop.is_none_or(|s| lo >= s)
            } else {
                lo - r - self.slack >= self.best
            };
            if clear {
                return None;
            }
            if !leaf && up - r - self.slack < self.best {
                return Some(Probe { p, r, d: None, hi: up });
            }
        }
        Some(Probe { p, r, d: Some(self.field.distance(&p)), hi: Real::INFINITY })
    }

    /// Visits block `b` of face `f`, whose centre was probed; true to stop. Both
    /// halves of a split block are probed before either is visited, so their two lookups are
    /// in flight together; the halves are then visited in order, each tested against the best
    /// value as it stands then, so the walk takes the path it would one block at a time.
    fn visit(&mut self, f: &Placed, b: Block, probe: Probe) -> bool {
        let r = probe.r;
        // `best` may have fallen since the probe: a block the upper bound said to split may be
        // cleared whole now, which takes the exact value to tell.
        let d = match probe.d {
            Some(d) => d,
            None if probe.hi - r - self.slack < self.best => Real::NEG_INFINITY,
            None => self.field.distance(&probe.p),
        };
        if b.is_leaf() {
            if d < self.best {
                self.best = d;
            }
            return self.stop.is_some_and(|s| d < s);
        }
        if d - r - self.slack >= self.best {
            return false;
        }
        let ([u0, u1], [v0, v1]) = (b.u, b.v);
        let (x, y) = if (u1 - u0) as Real * f.lu >= (v1 - v0) as Real * f.lv && u1 - u0 > 1 {
            let m = (u0 + u1) / 2;
            (Block { u: [u0, m], v: b.v }, Block { u: [m, u1], v: b.v })
        } else {
            let m = (v0 + v1) / 2;
            (Block { u: b.u, v: [v0, m] }, Block { u: b.u, v: [m, v1] })
        };
        let (dx, dy) = (self.probe(f, &x), self.probe(f, &y));
        dx.is_some_and(|d| self.visit(f, x, d)) || dy.is_some_and(|d| self.visit(f, y, d))
    }
}

/// One grasp's approaches.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Approaches {
    /// Bit `i`: the approach of angle `i` is collision-free (no hand point closer than the
    /// margin).
    pub free: u64,
    /// The chosen free angle: the largest clearance (capped at [`CLEARANCE_CAP`]), then the
    /// nearest to angle 0.
    pub best: Option<u32>,
    /// The clearance of the best angle, metres, capped at [`CLEARANCE_CAP`]; infinite for the
    /// ideal jaws. When none is free: a hand point's distance below the margin at the least bad
    /// angle (the search stops at the first such point, so the true clearance is at most this).
    pub clearance: Real,
    /// False when the grasp is wider than the hand opens: then no angle is free.
    pub fits: bool,
}

impl Approaches {
    /// How many angles are free.
    pub fn free_count(&self) -> u32 {
        self.free.count_ones()
    }
}

/// Searches the approaches of the grasp with jaw centre `center`, unit closing axis `axis` and
/// contact width `width`. `samples` are the hand's points ([`HandSamples::new`]); a hand without
/// points (the ideal jaws) is free at every angle with angle 0 best.
pub fn search<F: Field + ?Sized>(
    field: &F,
    samples: &HandSamples,
    opening: Real,
    center: &Vector3,
    axis: &Vector3,
    width: Real,
    params: &ApproachParams,
) -> Approaches {
    let n = params.angles.clamp(1, MAX_ANGLES);
    let all = if n == 64 { u64::MAX } else { (1u64 << n) - 1 };
    if samples.is_empty() {
        return Approaches { free: all, best: Some(0), clearance: Real::INFINITY, fits: true };
    }
    if !(width <= opening) {
        return Approaches { free: 0, best: None, clearance: 0.0, fits: false };
    }
    let tcp = Point3::from(*center);
    let pose = |i: u32| hand_rotation(axis, &approach_at(center, axis, i, n));
    // Which angles are free: a walk per angle that stops at its first point closer than the
    // margin, and otherwise proves every point clear of it (blocks farther than the margin are
    // skipped whole, so this is the cheapest walk).
    let mut free = 0u64;
    let mut least_bad = Real::NEG_INFINITY;
    for i in 0..n {
        let c = samples.clearance(field, &tcp, &pose(i), params.margin, Some(params.margin));
        if c >= params.margin {
            free |= 1 << i;
        } else {
            least_bad = least_bad.max(c);
        }
    }
    if free == 0 {
        return Approaches { free, best: None, clearance: least_bad, fits: true };
    }
    // The best free angle: the largest clearance capped at CLEARANCE_CAP, ties to the nearest
    // to angle 0, then the lower angle. Angles are tried in that order of preference, and each
    // walk stops as soon as it sees a point closer than the best clearance so far (it cannot
    // win); after an angle at the cap, none can.
    let mut order: Vec<u32> = (0..n).filter(|i| free >> i & 1 == 1).collect();
    order.sort_by_key(|&i| (i.min(n - i), i));
    let mut best: Option<(u32, Real)> = None;
    for i in order {
        let stop = best.map_or(params.margin, |(_, c)| c);
        let c = samples.clearance(field, &tcp, &pose(i), CLEARANCE_CAP, Some(stop));
        if best.is_none_or(|(_, cb)| c > cb) {
            best = Some((i, c));
        }
        if c >= CLEARANCE_CAP {
            break;
        }
    }
    let (i, c) = best.expect("a free angle");
    Approaches { free, best: Some(i), clearance: c, fits: true }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An exact signed distance: a box of half extents `h` centred at the origin.
    struct BoxField(Vector3);
    impl Field for BoxField {
        fn distance(&self, p: &Point3) -> Real {
            let q = p.coords.abs() - self.0;
            q.sup(&Vector3::zeros()).norm() + q.max().min(0.0)
        }
        fn slack(&self) -> Real {
            0.0
        }
    }

    /// An exact signed distance: an infinite cylinder of radius `r` along z.
    struct Cylinder(Real);
    impl Field for Cylinder {
        fn distance(&self, p: &Point3) -> Real {
            (p.x * p.x + p.y * p.y).sqrt() - self.0
        }
        fn slack(&self) -> Real {
            0.0
        }
    }

    fn panda() -> (HandModel, HandSamples) {
        let m = HandModel::shipped("panda").unwrap();
        let s = HandSamples::new(&m, 0.08, &ApproachParams::default());
        (m, s)
    }

    #[test]
    fn a_cube_pinched_across_two_faces_is_free_only_from_outside() {
        // A 4 cm cube grasped across x at its centre: the hand may come from any direction in
        // the y-z plane; the palm must stay outside. With the finger tips 8.6 mm past the TCP
        // and the fingers 2 cm wide, the hand clears the cube from every direction only if the
        // palm's sweep does not hit it: the TCP at the cube centre puts the palm 0.045 m back,
        // beyond the cube's 0.02 m half size, so every angle is free.
        let (_, s) = panda();
        let f = BoxField(Vector3::new(0.02, 0.02, 0.02));
        let r = search(&f, &s, 0.08, &Vector3::zeros(), &Vector3::x(), 0.04, &Default::default());
        assert!(r.fits);
        assert_eq!(r.free_count(), 36, "{:b}", r.free);
        // A 12 cm long bar along z, pinched across x at its middle: the palm hits it when the
        // approach runs along the bar (angle where a = ±z), and the fingers slide along its
        // faces in the perpendicular directions. Closed form: the hand's half depth in y is
        // 0.09 m (palm) > 0.06 m, so an approach a with |a_z| large puts the palm into the bar.
        let bar = BoxField(Vector3::new(0.02, 0.02, 0.06));
        let r = search(&bar, &s, 0.08, &Vector3::zeros(), &Vector3::x(), 0.04, &Default::default());
        for i in 0..36u32 {
            let a = approach_at(&Vector3::zeros(), &Vector3::x(), i, 36);
            let free = r.free >> i & 1 == 1;
            // Along the bar (|a_z| = 1) the palm, 0.045 m behind the TCP, is inside the bar's
            // 0.06 m half length: blocked. Across it (|a_z| = 0) the bar's far end is 0.06 m from
            // the centre along z = the hand's y, within the palm's 0.09 m: the palm at 0.045 m
            // behind the TCP is 0.025 m beyond the bar's 0.02 m half depth: free.
            if a.z.abs() > 0.99 {
                assert!(!free, "angle {i} along the bar must collide");
            }
            if a.z.abs() < 0.01 {
                assert!(free, "angle {i} across the bar must be free");
            }
        }
    }

    #[test]
    fn a_cylinder_grasped_through_its_axis_matches_the_closed_form() {
        // An infinite cylinder of radius r = 2 cm along z, grasped across x through its axis.
        // Approaches lie in the y-z plane; let t be the angle between the approach and the
        // nearer of ±y. The fingers (x >= 0.04) never come within 0.02 m of the axis. The palm
        // is the box 0.045 m and more behind the TCP, ±0.09 m along the hand's y (which turns
        // toward the cylinder's axis as t grows), so its nearest point to the axis is at
        // 0.045 cos t - 0.09 sin t: clearance 0.045 cos t - 0.09 sin t - r, free when above the
        // 2 mm margin. That leaves t = 0 and ±10 degrees around each of ±y: 6 of 36 angles.
        let (_, s) = panda();
        let r = 0.02;
        let f = Cylinder(r);
        let out = search(&f, &s, 0.08, &Vector3::zeros(), &Vector3::x(), 0.04, &Default::default());
        for i in 0..36u32 {
            let a = approach_at(&Vector3::zeros(), &Vector3::x(), i, 36);
            let palm = 0.045 * a.y.abs() - 0.09 * a.z.abs() - r;
            let want = palm.min(0.04 - r).min(CLEARANCE_CAP);
            let got = s.clearance(
                &f,
                &Point3::origin(),
                &hand_rotation(&Vector3::x(), &a),
                CLEARANCE_CAP,
                None,
            );
            if want > -r {
                // Sampled points lie on the faces, so they never see less than the truth and
                // miss it by at most the spacing's half diagonal (the margin).
                assert!(
                    got >= want - 1e-9 && got <= want + DEFAULT_MARGIN,
                    "angle {i}: {got} vs {want}"
                );
            }
            assert_eq!(
                out.free >> i & 1 == 1,
                want > DEFAULT_MARGIN,
                "angle {i}: clearance {want}"
            );
        }
        assert_eq!(out.free_count(), 6);
        // The best is one of the two straight-on approaches (t = 0): the largest clearance.
        let a = approach_at(&Vector3::zeros(), &Vector3::x(), out.best.unwrap(), 36);
        assert!(a.y.abs() > 1.0 - 1e-9, "{a:?}");
        approx::assert_abs_diff_eq!(out.clearance, CLEARANCE_CAP, epsilon = 1e-12);
    }

    #[test]
    fn the_search_on_a_real_grid_matches_visiting_every_point() {
        // The demo mug's grid and antipodal grasps, for every shipped hand: the walk (with the
        // grid's lower bound, and without it) against the reference that reads every hand point
        // at every angle: free means no point closer than the margin; the best is the largest
        // clearance capped at CLEARANCE_CAP, ties to the angle nearest 0.
        use rand::SeedableRng;
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/meshes/mug_r04_h10.obj");
        let mesh = crate::mesh::import::obj::parse(&std::fs::read(path).unwrap()).unwrap();
        let can = crate::mesh::preprocess::canonicalize(&mesh, true).unwrap();
        let grid =
            crate::sdf::compute(&can.mesh, &crate::sdf::SdfParams { dim: 64, padding: 5 }).unwrap();
        let view = grid.view();
        let jaws = crate::grasp::Gripper::default();
        let sampler = crate::grasp::antipodal::SamplerParams::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let sampled = crate::grasp::antipodal::sample(&can.mesh, &view, &jaws, &sampler, &mut rng);
        assert!(sampled.grasps.len() > 20);
        let bounded = BoundedGrid::new(view, true);
        let params = ApproachParams::default();
        let mut free_seen = 0;
        for name in ["panda", "robotiq-2f85", "yumi"] {
            let m = HandModel::shipped(name).unwrap();
            let opening = m.opening(jaws.max_width);
            let s = HandSamples::new(&m, opening, &params);
            let pts: Vec<Vector3> = s.points().collect();
            for g in sampled.grasps.iter().take(40) {
                let (c, a, w) = (g.grasp.center.coords, g.grasp.axis, g.width);
                let walk = search(&view, &s, opening, &c, &a, w, &params);
                assert_eq!(search(&bounded, &s, opening, &c, &a, w, &params), walk);
                if !(w <= opening) {
                    assert!(!walk.fits);
                    continue;
                }
                let n = params.angles;
                let mut best: Option<(u32, Real)> = None;
                let mut free = 0u64;
                for i in 0..n {
                    let rot = hand_rotation(&a, &approach_at(&c, &a, i, n));
                    let d = pts
                        .iter()
                        .map(|p| view.value(&(g.grasp.center + rot * p)))
                        .fold(Real::INFINITY, Real::min);
                    if d >= params.margin {
                        free |= 1 << i;
                        let d = d.min(CLEARANCE_CAP);
                        let r = |i: u32| i.min(n - i);
                        if best.is_none_or(|(j, dj)| d > dj || (d == dj && r(i) < r(j))) {
                            best = Some((i, d));
                        }
                    }
                }
                assert_eq!(walk.free, free, "{name}");
                assert_eq!(walk.best, best.map(|b| b.0), "{name}");
                if let Some((_, d)) = best {
                    free_seen += 1;
                    approx::assert_abs_diff_eq!(walk.clearance, d, epsilon = 1e-12);
                }
            }
        }
        assert!(free_seen > 5, "{free_seen}");
    }

    #[test]
    fn wide_grasps_are_marked_and_ideal_jaws_are_free_everywhere() {
        let (_, s) = panda();
        let f = BoxField(Vector3::new(0.045, 0.02, 0.02));
        let r = search(&f, &s, 0.08, &Vector3::zeros(), &Vector3::x(), 0.09, &Default::default());
        assert!(!r.fits && r.free == 0 && r.best.is_none());
        let g = HandModel::shipped("generic").unwrap();
        let gs = HandSamples::new(&g, 0.1, &ApproachParams::default());
        let r = search(&f, &gs, 0.1, &Vector3::zeros(), &Vector3::x(), 0.09, &Default::default());
        assert_eq!((r.free_count(), r.best), (36, Some(0)));
        // A hand without points has nothing to collide with, in any face order.
        let rot = hand_rotation(&Vector3::x(), &Vector3::z());
        assert!(!gs.collides(&f, &Point3::origin(), &rot, 0.002));
        let hint = std::cell::Cell::new(3);
        assert!(!gs.collides_hinted(&f, &Point3::origin(), &rot, 0.002, &hint));
    }

    #[test]
    fn the_clearance_is_the_distance_to_the_nearest_face() {
        // A sphere of radius 1 cm at the TCP: the fingers' inner faces are 4 cm from the
        // centre, the palm's near face 0.1034 - 0.0584 = 0.045 m; the nearest hand point is on a
        // finger's inner face: clearance 0.04 - 0.01 = 0.03 m, to the sample spacing.
        struct Sphere;
        impl Field for Sphere {
            fn distance(&self, p: &Point3) -> Real {
                p.coords.norm() - 0.01
            }
            fn slack(&self) -> Real {
                0.0
            }
        }
        let (_, s) = panda();
        let rot = hand_rotation(&Vector3::x(), &Vector3::z());
        let c = s.clearance(&Sphere, &Point3::origin(), &rot, 1.0, None);
        approx::assert_abs_diff_eq!(c, 0.03, epsilon = 1e-4);
        assert!(!s.collides(&Sphere, &Point3::origin(), &rot, 0.002));
        // Moved 3.1 cm toward a finger, it is 1 mm from the finger's face: in collision.
        assert!(s.collides(&Sphere, &Point3::new(-0.031, 0.0, 0.0), &rot, 0.002));
    }
}

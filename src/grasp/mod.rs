//! Parallel-jaw grasps: the grasp type, closing the jaws on a signed distance field to find the
//! contacts, and the antipodal sampler of DESIGN 2.3 ([`antipodal`]).
//!
//! A grasp is its jaw centre `x` and unit closing axis `v` in the object's canonical frame. Jaw 1
//! starts at `x - v w/2` and closes along `+v`; jaw 2 starts at `x + v w/2` and closes along
//! `-v`, where `w` is the gripper's maximum opening.

pub mod antipodal;

use crate::math::{GRIPPER_WIDTH, Point3, Real, Vector3};
use crate::sdf::{GridValues, SdfView};

/// The gripper's geometry.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gripper {
    /// Maximum jaw opening in metres (DESIGN: w = 0.1 m).
    pub max_width: Real,
}

impl Default for Gripper {
    fn default() -> Self {
        Gripper { max_width: GRIPPER_WIDTH }
    }
}

/// A parallel-jaw grasp in the object frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grasp {
    pub center: Point3,
    /// Unit closing axis: jaw 1 moves along `+axis`.
    pub axis: Vector3,
}

/// Where a jaw touches the surface: the point and the unit surface normal pointing into the
/// object (the direction the finger pushes).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact {
    /// Contact point in metres.
    pub point: Point3,
    /// Unit surface normal pointing into the object (the direction the finger pushes).
    pub normal: Vector3,
}

impl Contact {
    pub fn new(point: Point3, normal: Vector3) -> Self {
        Contact { point, normal }
    }
}

/// Why closing the jaws found no pair of contacts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CloseFailure {
    /// A jaw's open position is already inside the object: it is wider than the gripper there.
    TooWide,
    /// The jaws met without touching the object along this line.
    Missed,
    /// The surface normal at a contact could not be computed (zero gradient).
    NoNormal,
}

/// Closes the jaws of `grasp` from full opening onto the surface of `sdf`, returning the two
/// contacts (jaw 1 first). Contacts are found by line search on the grid (|sdf| far below a
/// voxel); normals come from the grid's gradient.
pub fn close_jaws<V: ?Sized + GridValues>(
    sdf: &SdfView<'_, V>,
    grasp: &Grasp,
    gripper: &Gripper,
) -> Result<[Contact; 2], CloseFailure> {
    let half = 0.5 * gripper.max_width;
    let v = grasp.axis;
    let start1 = grasp.center - v * half;
    let start2 = grasp.center + v * half;
    if sdf.value(&start1) <= 0.0 || sdf.value(&start2) <= 0.0 {
        return Err(CloseFailure::TooWide);
    }
    let (t1, p1) =
        sdf.find_zero_crossing(&start1, &v, gripper.max_width).ok_or(CloseFailure::Missed)?;
    let (t2, p2) =
        sdf.find_zero_crossing(&start2, &(-v), gripper.max_width).ok_or(CloseFailure::Missed)?;
    if t1 + t2 > gripper.max_width {
        return Err(CloseFailure::Missed);
    }
    let n1 = inward_normal(sdf, &p1).ok_or(CloseFailure::NoNormal)?;
    let n2 = inward_normal(sdf, &p2).ok_or(CloseFailure::NoNormal)?;
    Ok([Contact { point: p1, normal: n1 }, Contact { point: p2, normal: n2 }])
}

/// Minus the normalised gradient: the surface normal pointing into the object.
pub fn inward_normal<V: ?Sized + GridValues>(sdf: &SdfView<'_, V>, p: &Point3) -> Option<Vector3> {
    let g = sdf.gradient(p);
    let n = g.norm();
    (n > 1e-12 && n.is_finite()).then(|| -g / n)
}

/// True when both contacts see the closing force inside their friction cones: the angle between
/// each jaw's closing direction and the contact's inward normal is at most `atan(mu)`.
pub fn is_antipodal(grasp: &Grasp, contacts: &[Contact; 2], friction: Real) -> bool {
    let cos_max = (1.0 / (1.0 + friction * friction)).sqrt(); // cos(atan(mu))
    contacts[0].normal.dot(&grasp.axis) >= cos_max
        && contacts[1].normal.dot(&(-grasp.axis)) >= cos_max
}

/// The moment arms of the contacts about the centre of mass (the canonical origin).
pub fn moment_arms(contacts: &[Contact; 2]) -> [Vector3; 2] {
    [contacts[0].point.coords, contacts[1].point.coords]
}

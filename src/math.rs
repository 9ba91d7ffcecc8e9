//! Scalar, point and transform aliases shared by every stage, and the tolerances they use.
//!
//! Everything geometric is `f64` in metres. Names state their frame: `p_obj` is a point in the
//! object's canonical frame, `obj_from_file` maps file coordinates into it.

pub use nalgebra;

/// The one scalar type of the geometry code.
pub type Real = f64;
pub type Point3 = nalgebra::Point3<Real>;
pub type Vector3 = nalgebra::Vector3<Real>;
pub type Matrix3 = nalgebra::Matrix3<Real>;
pub type Matrix4 = nalgebra::Matrix4<Real>;
pub type Isometry3 = nalgebra::Isometry3<Real>;
pub type UnitQuaternion = nalgebra::UnitQuaternion<Real>;

/// Twice a triangle's area below this (in squared file units, relative to the mesh scale) counts
/// as degenerate.
pub const DEGENERATE_REL_AREA: Real = 1e-14;

/// The parallel-jaw gripper's maximum opening in metres (DESIGN 2.1, w = 0.1 m).
pub const GRIPPER_WIDTH: Real = 0.1;

/// Synthetic meshes are scaled so their smallest bounding-box side is this fraction of the
/// gripper width. DESIGN 2.1 asks that the side "fits" the gripper; at exactly w the jaws would
/// open onto the surface and no grasp across that side could close, so we leave 20% clearance
/// (every grasp tilted within a mu = 0.5 friction cone across the thinnest side still fits).
pub const SYNTHETIC_FIT: Real = 0.8;

/// The deterministic right-handed tangent basis `(t1, t2)` of the unit vector `n` (Duff et al.
/// 2017, "Building an Orthonormal Basis, Revisited", listing 3): `t1`, `t2`, `n` are
/// orthonormal and `t1 x t2 = n`. Friction cones and gripper frames both use it.
pub fn tangent_basis(n: &Vector3) -> (Vector3, Vector3) {
    let sign = 1.0_f64.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    let t1 = Vector3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x);
    let t2 = Vector3::new(b, sign + n.y * n.y * a, -n.y);
    (t1, t2)
}

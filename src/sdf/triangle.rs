//! Exact single-triangle primitives shared by the builder and the brute-force reference: the
//! closest point on a triangle and the signed solid angle a triangle subtends at a point.
//!
//! Both work on plain `[f64; 3]` so the hot loops need no conversions.

/// `[f64; 3]` helpers; tiny and `#[inline]` so the optimiser sees straight-line arithmetic.
#[inline]
pub(crate) fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
pub(crate) fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
pub(crate) fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
#[inline]
pub(crate) fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}
#[inline]
fn add_scaled(a: [f64; 3], s: f64, b: [f64; 3]) -> [f64; 3] {
    [a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2]]
}

/// The point of triangle `abc` closest to `p` (Ericson, "Real-Time Collision Detection" 5.1.5:
/// Voronoi regions of the vertices, then the edges, then the face). Degenerate triangles fall
/// through to the edge and vertex cases, so the answer is still a point of the (flat) triangle.
pub fn closest_point(p: [f64; 3], a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> [f64; 3] {
    let ab = sub(b, a);
    let ac = sub(c, a);
    let ap = sub(p, a);
    let d1 = dot(ab, ap);
    let d2 = dot(ac, ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = sub(p, b);
    let d3 = dot(ab, bp);
    let d4 = dot(ac, bp);
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return add_scaled(a, v, ab);
    }
    let cp = sub(p, c);
    let d5 = dot(ab, cp);
    let d6 = dot(ac, cp);
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return add_scaled(a, w, ac);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return add_scaled(b, w, sub(c, b));
    }
    let denom = va + vb + vc;
    if denom.abs() <= f64::MIN_POSITIVE || !denom.is_finite() {
        // Collinear corners that slipped through the region tests: take the best edge point.
        return closest_on_edges(p, a, b, c);
    }
    let inv = 1.0 / denom;
    let v = vb * inv;
    let w = vc * inv;
    add_scaled(add_scaled(a, v, ab), w, ac)
}

fn closest_on_segment(p: [f64; 3], a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    let ab = sub(b, a);
    let l2 = dot(ab, ab);
    let t = if l2 > 0.0 { (dot(sub(p, a), ab) / l2).clamp(0.0, 1.0) } else { 0.0 };
    add_scaled(a, t, ab)
}

fn closest_on_edges(p: [f64; 3], a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> [f64; 3] {
    let mut best = closest_on_segment(p, a, b);
    let mut best_d = dot(sub(p, best), sub(p, best));
    for q in [closest_on_segment(p, b, c), closest_on_segment(p, c, a)] {
        let d = dot(sub(p, q), sub(p, q));
        if d < best_d {
            best_d = d;
            best = q;
        }
    }
    best
}

/// Squared distance from `p` to triangle `abc`.
#[inline]
pub fn distance_squared(p: [f64; 3], a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> f64 {
    let q = closest_point(p, a, b, c);
    let d = sub(p, q);
    dot(d, d)
}

/// Signed solid angle (steradians) of triangle `abc` seen from `p`, by van Oosterom and
/// Strackee (1983): positive when `p` lies behind the triangle, i.e. on the side its
/// counter-clockwise normal points away from. Summed over a closed outward-facing mesh it is
/// 4 pi inside and 0 outside; a point on the triangle's plane gets 0.
#[inline]
pub fn solid_angle(p: [f64; 3], a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> f64 {
    let a = sub(a, p);
    let b = sub(b, p);
    let c = sub(c, p);
    let la = norm(a);
    let lb = norm(b);
    let lc = norm(c);
    let det = dot(a, cross(b, c));
    let den = la * lb * lc + dot(a, b) * lc + dot(b, c) * la + dot(c, a) * lb;
    2.0 * det.atan2(den)
}

#[cfg(test)]
mod tests {
    use super::*;

    const A: [f64; 3] = [0.0, 0.0, 0.0];
    const B: [f64; 3] = [1.0, 0.0, 0.0];
    const C: [f64; 3] = [0.0, 1.0, 0.0];

    #[test]
    fn closest_point_regions() {
        // Face, edge and vertex regions of the unit right triangle.
        let q = closest_point([0.2, 0.2, 3.0], A, B, C);
        assert!((q[0] - 0.2).abs() < 1e-15 && (q[1] - 0.2).abs() < 1e-15 && q[2] == 0.0);
        assert_eq!(closest_point([0.5, -1.0, 1.0], A, B, C), [0.5, 0.0, 0.0]);
        assert_eq!(closest_point([-1.0, -1.0, 0.0], A, B, C), A);
        assert_eq!(closest_point([2.0, -0.5, 0.0], A, B, C), B);
        let q = closest_point([1.0, 1.0, 0.0], A, B, C);
        assert!((q[0] - 0.5).abs() < 1e-15 && (q[1] - 0.5).abs() < 1e-15);
        assert!((distance_squared([0.2, 0.2, -2.0], A, B, C) - 4.0).abs() < 1e-15);
    }

    #[test]
    fn closest_point_degenerate_triangle() {
        // All three corners on a line: the triangle is the segment from (0,0,0) to (2,0,0).
        let q = closest_point([1.0, 1.0, 0.0], A, [2.0, 0.0, 0.0], B);
        assert!((q[0] - 1.0).abs() < 1e-12 && q[1].abs() < 1e-12);
        let q = closest_point([5.0, 0.0, 0.0], A, A, A);
        assert_eq!(q, A);
    }

    #[test]
    fn solid_angle_of_octant() {
        // The triangle with corners on the three unit axes covers one octant of directions from
        // the origin: 4 pi / 8. Its counter-clockwise normal points away from the origin.
        let w = solid_angle([0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]);
        assert!((w - std::f64::consts::PI / 2.0).abs() < 1e-12);
        let w = solid_angle([0.0; 3], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]);
        assert!((w + std::f64::consts::PI / 2.0).abs() < 1e-12);
        assert_eq!(solid_angle([3.0, 3.0, 0.0], A, B, C), 0.0);
    }
}

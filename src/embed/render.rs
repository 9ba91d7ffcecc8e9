//! Depth views of a mesh by ray casting (DESIGN 2.6): the 50 virtual cameras, a ray-casting
//! bounding volume hierarchy over the triangles, and the depth images the CNN reads.
//!
//! # Cameras
//!
//! Let `c` be the centre of the mesh's bounding box and `R` its largest side. Camera `(k, j, i)`,
//! `k` in 0..2, `j` in 0..5, `i` in 0..5, sits at `c + r_k * Q_ji * z` with `r_0 = R`, `r_1 = 2R`
//! and `Q_ji = Rz(phi_i) * Ry(theta_j)`, where
//!
//! - `phi_i = i * 2pi/5` is the azimuth about +z, and
//! - `theta_j = pi/10 + j * 2pi/5` is the "elevation" step: a rotation about the camera's own
//!   horizontal axis, measured from +z and taken over the whole great circle, so the five steps
//!   of 2pi/5 go round the sphere once. The pi/10 offset keeps every camera off the poles and
//!   makes the grid free of duplicates: `theta` = 18, 90 and 162 degrees are polar angles at
//!   azimuth `phi_i`, while 234 and 306 degrees come out as polar angles 126 and 54 degrees at
//!   azimuth `phi_i + pi`, which is 36 degrees off the grid of the other rings. The 25
//!   directions thus lie on five latitude rings (polar angle 18, 54, 90, 126, 162 degrees), five
//!   cameras each, alternate rings turned by 36 degrees.
//!
//! The view index is `25 k + 5 j + i` (radius-major, then elevation, then azimuth).
//!
//! Each camera's frame is `Q_ji` itself (OpenGL convention): it looks along its own -z, towards
//! `c`; image columns advance along its +x and rows advance along its -y (row 0 is the top).
//!
//! # Images
//!
//! Perspective, square, `size x size` pixels (default [`VIEW_SIZE`] = 32) with a full field of
//! view of [`FOV_DEG`] = 60 degrees; the ray of pixel (row `v`, column `u`) points along
//! `(s (2(u + 0.5)/size - 1), s (1 - 2(v + 0.5)/size), -1)` in the camera frame, with
//! `s = tan(fov / 2)`. From `2R` the whole object is in view; from `R` it fills the image and its
//! far ends may be cut off, a close-up. Rays hit both sides of every triangle (CAD meshes are
//! rarely consistently oriented). The raw depth of a pixel is the z-depth of the nearest hit
//! (distance along the optical axis), `INFINITY` for a miss. The CNN reads the normalised
//! intensity `clamp(0.5 + (r - z) / (2R), 0, 1)`, 0 for a miss: 0.5 at the depth of the centre,
//! brighter when nearer, and invariant to the object's scale.

use nalgebra::{Point3, Rotation3, Vector3};
use rayon::prelude::*;

use crate::mesh::TriMesh;

/// Number of virtual cameras: 5 azimuths x 5 elevations x 2 radii.
pub const NUM_VIEWS: usize = 50;
/// Default image side in pixels (the shipped model's input size).
pub const VIEW_SIZE: usize = 32;
/// Default full field of view in degrees.
pub const FOV_DEG: f64 = 60.0;

/// Number of azimuth and of elevation steps.
const STEPS: usize = 5;

/// One virtual camera: where it is and how it is turned.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// `p_obj = obj_from_cam * p_cam + eye_obj`: the columns are the camera's x, y, z axes in the object
    /// frame; it looks along -z.
    pub obj_from_cam: Rotation3<f64>,
    /// The camera centre in the object frame.
    pub eye_obj: Point3<f64>,
    /// Distance from the look-at point (R or 2R).
    pub radius: f64,
}

/// How views are rendered.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewParams {
    /// Image side in pixels.
    pub size: usize,
    /// Full field of view in degrees.
    pub fov_deg: f64,
}

impl Default for ViewParams {
    fn default() -> Self {
        ViewParams { size: VIEW_SIZE, fov_deg: FOV_DEG }
    }
}

/// The 50 cameras of the module docs, around `center` at radii `scale` and `2 scale`, in view
/// index order.
pub fn cameras(center: Point3<f64>, scale: f64) -> Vec<Camera> {
    let step = 2.0 * std::f64::consts::PI / STEPS as f64;
    let mut out = Vec::with_capacity(NUM_VIEWS);
    for k in 0..2 {
        let radius = scale * (k + 1) as f64;
        for j in 0..STEPS {
            let theta = std::f64::consts::PI / 10.0 + j as f64 * step;
            for i in 0..STEPS {
                let phi = i as f64 * step;
                let q = Rotation3::from_axis_angle(&Vector3::z_axis(), phi)
                    * Rotation3::from_axis_angle(&Vector3::y_axis(), theta);
                let eye_obj = center + q * Vector3::z() * radius;
                out.push(Camera { obj_from_cam: q, eye_obj, radius });
            }
        }
    }
    out
}

/// The rendered views of one object.
#[derive(Clone, Debug, PartialEq)]
pub struct Views {
    /// Image side in pixels.
    pub size: usize,
    /// `NUM_VIEWS * size * size` CNN intensities in view, row, column order (see the module
    /// docs), ready to be read as a `[NUM_VIEWS, 1, size, size]` tensor.
    pub pixels: Vec<f32>,
    /// The scale `R` (largest bounding-box side) the cameras were placed with.
    pub scale: f64,
}

impl Views {
    /// The intensities of view `v`.
    pub fn view(&self, v: usize) -> &[f32] {
        let n = self.size * self.size;
        &self.pixels[v * n..(v + 1) * n]
    }
}

/// Renders the 50 views of `mesh` (normally already canonical) as CNN intensities, one view per
/// rayon task. The result depends only on the mesh and `params`. A mesh without faces gives
/// all-background images.
pub fn render_views(mesh: &TriMesh, params: &ViewParams) -> Views {
    let (center, scale) = match mesh.aabb() {
        Some(b) => (b.center(), b.extent().max()),
        None => (Point3::origin(), 1.0),
    };
    // A flat or point-like mesh still needs a positive scale to place the cameras.
    let scale = if scale > 0.0 && scale.is_finite() { scale } else { 1.0 };
    let bvh = RayBvh::new(mesh);
    let cams = cameras(center, scale);
    let n = params.size * params.size;
    let mut pixels = vec![0.0f32; NUM_VIEWS * n];
    pixels.par_chunks_mut(n).zip(cams.par_iter()).for_each(|(img, cam)| {
        let depth = render_depth(&bvh, cam, params);
        for (p, z) in img.iter_mut().zip(&depth) {
            *p = intensity(*z, cam.radius, scale);
        }
    });
    Views { size: params.size, pixels, scale }
}

/// The CNN intensity of raw depth `z` seen from a camera at distance `radius`, scale `scale`.
#[inline]
pub fn intensity(z: f64, radius: f64, scale: f64) -> f32 {
    if z.is_finite() { (0.5 + (radius - z) / (2.0 * scale)).clamp(0.0, 1.0) as f32 } else { 0.0 }
}

/// Raw z-depth image (row-major, `INFINITY` for a miss) of `bvh` seen by `cam`.
pub fn render_depth(bvh: &RayBvh, cam: &Camera, params: &ViewParams) -> Vec<f64> {
    let size = params.size;
    let s = (params.fov_deg.to_radians() / 2.0).tan();
    let origin = cam.eye_obj;
    let mut out = Vec::with_capacity(size * size);
    let mut stack = Vec::with_capacity(64);
    for v in 0..size {
        let y = s * (1.0 - 2.0 * (v as f64 + 0.5) / size as f64);
        for u in 0..size {
            let x = s * (2.0 * (u as f64 + 0.5) / size as f64 - 1.0);
            // With the optical component of the direction equal to 1, the ray parameter of a
            // hit is its z-depth.
            let dir = cam.obj_from_cam * Vector3::new(x, y, -1.0);
            out.push(bvh.cast_with(&origin, &dir, &mut stack).unwrap_or(f64::INFINITY));
        }
    }
    out
}

/// Triangles per leaf at most.
const LEAF_SIZE: usize = 4;
/// Candidate split planes per axis in the binned surface-area-heuristic build.
const BINS: usize = 16;
/// Nodes with more items than this try only their longest axis.
const SINGLE_AXIS_ABOVE: usize = 1024;

#[derive(Clone, Copy, Debug)]
struct Node {
    lo: [f32; 3],
    hi: [f32; 3],
    /// Leaf: index of its first triangle. Internal: index of the right child (the left child is
    /// the next node).
    first: u32,
    /// Leaf: number of triangles (>= 1). Internal: 0.
    count: u32,
}

/// A bounding volume hierarchy for ray casting, in flat arrays: `nodes` in depth-first order and
/// the triangles, permuted by the build, as a corner and two edge vectors. Single precision is
/// plenty for depth images and halves the memory traffic; hits are reported in `f64`.
#[derive(Clone, Debug)]
pub struct RayBvh {
    nodes: Vec<Node>,
    /// Per triangle: `a`, `b - a`, `c - a`.
    tris: Vec<[[f32; 3]; 3]>,
}

struct Item {
    lo: [f32; 3],
    hi: [f32; 3],
    centroid: [f32; 3],
    id: u32,
}

impl RayBvh {
    /// Builds the hierarchy over the faces of `mesh` with a binned surface-area heuristic. The
    /// build is sequential and its ties are broken by index, so the tree depends only on the mesh.
    pub fn new(mesh: &TriMesh) -> RayBvh {
        let src: Vec<[[f32; 3]; 3]> = (0..mesh.faces.len())
            .map(|f| mesh.triangle(f).map(|p| [p.x as f32, p.y as f32, p.z as f32]))
            .collect();
        let mut items: Vec<Item> = src
            .iter()
            .enumerate()
            .map(|(i, t)| {
                let mut lo = t[0];
                let mut hi = t[0];
                for v in &t[1..] {
                    for a in 0..3 {
                        lo[a] = lo[a].min(v[a]);
                        hi[a] = hi[a].max(v[a]);
                    }
                }
                let centroid = [0, 1, 2].map(|a| 0.5 * (lo[a] + hi[a]));
                Item { lo, hi, centroid, id: i as u32 }
            })
            .collect();
        let mut bvh = RayBvh {
            nodes: Vec::with_capacity(2 * items.len() / LEAF_SIZE + 1),
            tris: Vec::with_capacity(items.len()),
        };
        if !items.is_empty() {
            bvh.build(&mut items, &src);
        }
        bvh
    }

    fn build(&mut self, items: &mut [Item], src: &[[[f32; 3]; 3]]) -> usize {
        let index = self.nodes.len();
        let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
        let (mut clo, mut chi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
        for it in items.iter() {
            for a in 0..3 {
                lo[a] = lo[a].min(it.lo[a]);
                hi[a] = hi[a].max(it.hi[a]);
                clo[a] = clo[a].min(it.centroid[a]);
                chi[a] = chi[a].max(it.centroid[a]);
            }
        }
        self.nodes.push(Node { lo, hi, first: 0, count: 0 });
        let split = if items.len() <= LEAF_SIZE { None } else { sah_split(items, &clo, &chi) };
        let Some(mid) = split else {
            self.nodes[index].first = self.tris.len() as u32;
            self.nodes[index].count = items.len() as u32;
            for it in items.iter() {
                let [a, b, c] = src[it.id as usize];
                self.tris.push([a, sub(b, a), sub(c, a)]);
            }
            return index;
        };
        let (left, right) = items.split_at_mut(mid);
        self.build(left, src);
        let r = self.build(right, src);
        self.nodes[index].first = r as u32;
        index
    }

    /// Distance `t` along `dir` from `origin` to the nearest triangle hit with `t > 0`, either
    /// side; `None` when the ray misses everything.
    pub fn cast(&self, origin: &Point3<f64>, dir: &Vector3<f64>) -> Option<f64> {
        self.cast_with(origin, dir, &mut Vec::new())
    }

    /// [`RayBvh::cast`] with a caller-owned traversal stack, so casting many rays allocates once.
    pub fn cast_with(
        &self,
        origin: &Point3<f64>,
        dir: &Vector3<f64>,
        stack: &mut Vec<u32>,
    ) -> Option<f64> {
        if self.nodes.is_empty() {
            return None;
        }
        let o = [origin.x as f32, origin.y as f32, origin.z as f32];
        let d = [dir.x as f32, dir.y as f32, dir.z as f32];
        // Division by a zero component gives an infinite slab, which the min/max below handle.
        let inv = d.map(|x| 1.0 / x);
        let mut best = f32::INFINITY;
        stack.clear();
        stack.push(0);
        while let Some(index) = stack.pop() {
            let node = &self.nodes[index as usize];
            if slab(node, &o, &inv) >= best {
                continue;
            }
            if node.count > 0 {
                let first = node.first as usize;
                for t in &self.tris[first..first + node.count as usize] {
                    if let Some(h) = hit(t, &o, &d)
                        && h < best
                    {
                        best = h;
                    }
                }
                continue;
            }
            let left = index + 1;
            let right = node.first;
            let tl = slab(&self.nodes[left as usize], &o, &inv);
            let tr = slab(&self.nodes[right as usize], &o, &inv);
            // Push the farther child first so the nearer is searched first and tightens `best`.
            let (near, far, tnear, tfar) =
                if tl <= tr { (left, right, tl, tr) } else { (right, left, tr, tl) };
            if tfar < best {
                stack.push(far);
            }
            if tnear < best {
                stack.push(near);
            }
        }
        best.is_finite().then_some(best as f64)
    }
}

/// Chooses a split of `items` by a binned surface-area heuristic over the centroid bounds, sorts
/// them into the two halves and returns the size of the left half; `None` when no split beats a
/// leaf.
fn sah_split(items: &mut [Item], clo: &[f32; 3], chi: &[f32; 3]) -> Option<usize> {
    let mut best: Option<(f32, usize, usize)> = None; // (cost, axis, bin boundary)
    // Large nodes are split along their longest centroid axis only, which costs a third and
    // loses little: the other axes rarely win there. Small nodes try all three.
    let longest = (0..3).fold(0, |m, a| if chi[a] - clo[a] > chi[m] - clo[m] { a } else { m });
    let axes = if items.len() > SINGLE_AXIS_ABOVE { longest..longest + 1 } else { 0..3 };
    for axis in axes {
        let ext = chi[axis] - clo[axis];
        if ext.is_nan() || ext <= 0.0 {
            continue;
        }
        let bin_of = |c: f32| (((c - clo[axis]) / ext * BINS as f32) as usize).min(BINS - 1);
        let mut count = [0usize; BINS];
        let mut blo = [[f32::INFINITY; 3]; BINS];
        let mut bhi = [[f32::NEG_INFINITY; 3]; BINS];
        for it in items.iter() {
            let b = bin_of(it.centroid[axis]);
            count[b] += 1;
            for a in 0..3 {
                blo[b][a] = blo[b][a].min(it.lo[a]);
                bhi[b][a] = bhi[b][a].max(it.hi[a]);
            }
        }
        // Sweep from the right to get each suffix's area, then from the left.
        let mut right_area = [0.0f32; BINS];
        let mut right_count = [0usize; BINS];
        let (mut lo, mut hi, mut n) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3], 0usize);
        for b in (1..BINS).rev() {
            grow(&mut lo, &mut hi, &blo[b], &bhi[b]);
            n += count[b];
            right_area[b] = half_area(&lo, &hi);
            right_count[b] = n;
        }
        let (mut lo, mut hi, mut n) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3], 0usize);
        for b in 1..BINS {
            grow(&mut lo, &mut hi, &blo[b - 1], &bhi[b - 1]);
            n += count[b - 1];
            if n == 0 || right_count[b] == 0 {
                continue;
            }
            let cost = half_area(&lo, &hi) * n as f32 + right_area[b] * right_count[b] as f32;
            if best.is_none_or(|(c, _, _)| cost < c) {
                best = Some((cost, axis, b));
            }
        }
    }
    let (cost, axis, boundary) = best?;
    // A leaf costs one test per item over the node's own area; keep splitting large nodes anyway
    // so leaves stay small.
    let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for it in items.iter() {
        grow(&mut lo, &mut hi, &it.lo, &it.hi);
    }
    if cost >= half_area(&lo, &hi) * items.len() as f32 && items.len() <= 2 * LEAF_SIZE {
        return None;
    }
    let ext = chi[axis] - clo[axis];
    let is_left = |it: &Item| {
        (((it.centroid[axis] - clo[axis]) / ext * BINS as f32) as usize).min(BINS - 1) < boundary
    };
    // An in-place partition; it depends only on the item order, so the tree stays a function of
    // the input alone.
    let (mut i, mut j) = (0, items.len());
    while i < j {
        if is_left(&items[i]) {
            i += 1;
        } else {
            j -= 1;
            items.swap(i, j);
        }
    }
    let mid = i;
    Some(mid)
}

#[inline]
fn grow(lo: &mut [f32; 3], hi: &mut [f32; 3], blo: &[f32; 3], bhi: &[f32; 3]) {
    for a in 0..3 {
        lo[a] = lo[a].min(blo[a]);
        hi[a] = hi[a].max(bhi[a]);
    }
}

#[inline]
fn half_area(lo: &[f32; 3], hi: &[f32; 3]) -> f32 {
    let d = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
    if d[0] < 0.0 {
        return 0.0;
    }
    d[0] * d[1] + d[1] * d[2] + d[2] * d[0]
}

#[inline]
fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline]
fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

#[inline]
fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Entry parameter of the ray into the node's box, `INFINITY` when it misses or the box lies
/// behind the origin.
#[inline]
fn slab(node: &Node, o: &[f32; 3], inv: &[f32; 3]) -> f32 {
    let mut tmin = 0.0f32;
    let mut tmax = f32::INFINITY;
    for a in 0..3 {
        let t0 = (node.lo[a] - o[a]) * inv[a];
        let t1 = (node.hi[a] - o[a]) * inv[a];
        // NaN (0 * inf, a ray in the slab's plane) must not shrink the interval: f32::min and
        // max return the other operand.
        tmin = tmin.max(t0.min(t1));
        tmax = tmax.min(t0.max(t1));
    }
    if tmin <= tmax { tmin } else { f32::INFINITY }
}

/// Möller–Trumbore intersection with triangle `(a, e1, e2)`, either side; the hit parameter when
/// it is positive.
#[inline]
fn hit(t: &[[f32; 3]; 3], o: &[f32; 3], d: &[f32; 3]) -> Option<f32> {
    let [a, e1, e2] = *t;
    let p = cross(*d, e2);
    let det = dot(e1, p);
    if det.abs() < 1e-20 {
        return None;
    }
    let inv = 1.0 / det;
    let s = sub(*o, a);
    let u = dot(s, p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = cross(s, e1);
    let v = dot(*d, q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let h = dot(e2, q) * inv;
    (h > 0.0).then_some(h)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// An icosphere of radius `r` about `c`, subdivided `level` times (the shared test shape).
    pub(crate) fn icosphere(c: Point3<f64>, r: f64, level: usize) -> TriMesh {
        crate::sdf::testmesh::icosphere(level as u32, r, [c.x, c.y, c.z])
    }

    /// The documented ray direction of pixel (v, u), optical component 1.
    fn ray_dir(cam: &Camera, params: &ViewParams, v: usize, u: usize) -> Vector3<f64> {
        let s = (params.fov_deg.to_radians() / 2.0).tan();
        let n = params.size as f64;
        cam.obj_from_cam
            * Vector3::new(
                s * (2.0 * (u as f64 + 0.5) / n - 1.0),
                s * (1.0 - 2.0 * (v as f64 + 0.5) / n),
                -1.0,
            )
    }

    /// Analytic z-depth where the pixel's ray meets the sphere, for a camera looking at its centre.
    fn sphere_depth(
        cam: &Camera,
        params: &ViewParams,
        center: Point3<f64>,
        r: f64,
        v: usize,
        u: usize,
    ) -> f64 {
        let d = ray_dir(cam, params, v, u);
        // |o + t d - c|^2 = r^2, nearest root.
        let oc = cam.eye_obj - center;
        let (a, b, cc) = (d.dot(&d), 2.0 * oc.dot(&d), oc.dot(&oc) - r * r);
        (-b - (b * b - 4.0 * a * cc).sqrt()) / (2.0 * a)
    }

    #[test]
    fn camera_grid_matches_the_documented_placement() {
        let c = Point3::new(0.1, -0.2, 0.3);
        let cams = cameras(c, 2.0);
        assert_eq!(cams.len(), NUM_VIEWS);
        for (idx, cam) in cams.iter().enumerate() {
            let (k, j, i) = (idx / 25, (idx / 5) % 5, idx % 5);
            let radius = 2.0 * (k + 1) as f64;
            assert_relative_eq!(cam.radius, radius);
            assert_relative_eq!((cam.eye_obj - c).norm(), radius, epsilon = 1e-12);
            // Looks at the centre: -z of the camera points from the eye to the centre.
            let fwd = cam.obj_from_cam * -Vector3::z();
            assert_relative_eq!(fwd, (c - cam.eye_obj).normalize(), epsilon = 1e-12);
            // The documented angles.
            let theta = std::f64::consts::PI / 10.0 + j as f64 * 0.4 * std::f64::consts::PI;
            let phi = i as f64 * 0.4 * std::f64::consts::PI;
            let dir = Vector3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos());
            assert_relative_eq!((cam.eye_obj - c) / radius, dir, epsilon = 1e-12);
        }
        // Every direction is distinct, and the polar angles form the five documented rings.
        let mut polar: Vec<i64> = cams[..25]
            .iter()
            .map(|cam| ((cam.eye_obj - c).normalize().z.acos().to_degrees()).round() as i64)
            .collect();
        polar.sort();
        polar.dedup();
        assert_eq!(polar, vec![18, 54, 90, 126, 162]);
        for a in 0..25 {
            for b in 0..a {
                assert!(
                    (cams[a].eye_obj - cams[b].eye_obj).norm() > 0.5,
                    "views {a} and {b} coincide"
                );
            }
        }
    }

    #[test]
    fn sphere_depth_is_analytic_and_rotationally_symmetric() {
        let center = Point3::new(0.0, 0.0, 0.0);
        let r = 0.5;
        let mesh = icosphere(center, r, 5);
        let bvh = RayBvh::new(&mesh);
        let params = ViewParams::default();
        let n = params.size;
        // The mesh's bounding box is (nearly) the sphere's, so R = 2r.
        let cams = cameras(center, 1.0);
        // Polygonal sphere: its faces lie inside the true sphere by at most r (1 - cos(edge/2)).
        let tol = 2e-3 * r;
        for cam in [&cams[0], &cams[12], &cams[37]] {
            let depth = render_depth(&bvh, cam, &params);
            // The four centre pixels see the sphere almost head on, at the analytic depth, which
            // is close to radius - r.
            for (v, u) in
                [(n / 2 - 1, n / 2 - 1), (n / 2 - 1, n / 2), (n / 2, n / 2 - 1), (n / 2, n / 2)]
            {
                let z = depth[v * n + u];
                assert_relative_eq!(z, sphere_depth(cam, &params, center, r, v, u), epsilon = tol);
                assert_relative_eq!(z, cam.radius - r, epsilon = 0.02 * r);
            }
            for v in 0..n {
                for u in 0..n {
                    let z = depth[v * n + u];
                    let exact = sphere_depth(cam, &params, center, r, v, u);
                    // Where the ray passes from the centre, in units of r: near 1 it grazes the
                    // sphere, and the polygon's depth there departs from the sphere's quickly.
                    let d = ray_dir(cam, &params, v, u);
                    let offset = (cam.eye_obj - center).cross(&d).norm() / d.norm() / r;
                    let tight = offset < 0.8;
                    if exact.is_finite() {
                        if tight {
                            assert_relative_eq!(z, exact, epsilon = tol);
                        } else if z.is_finite() {
                            // Grazing rays may miss the polygonal sphere altogether.
                            assert_relative_eq!(z, exact, epsilon = 0.1 * r);
                        }
                    } else {
                        assert!(z.is_infinite(), "pixel ({v}, {u}) hit outside the sphere");
                    }
                    // The square's symmetries (transpose, quarter turn, mirror, anti-transpose)
                    // map the image onto itself wherever the polygon follows the sphere closely.
                    if tight {
                        for (sv, su) in
                            [(u, v), (n - 1 - u, v), (v, n - 1 - u), (n - 1 - u, n - 1 - v)]
                        {
                            assert_relative_eq!(z, depth[sv * n + su], epsilon = 2.0 * tol);
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn cameras_use_the_largest_box_side() {
        // A 0.2 x 0.1 x 0.05 box off the origin: R = 0.2, cameras at 0.2 and 0.4 from its centre.
        let mesh = crate::sdf::testmesh::subdivided_box([1.0, 0.0, 0.0], [1.2, 0.1, 0.05], 1);
        let views = render_views(&mesh, &ViewParams::default());
        assert_relative_eq!(views.scale, 0.2, epsilon = 1e-12);
        assert_eq!(views.pixels.len(), NUM_VIEWS * VIEW_SIZE * VIEW_SIZE);
        // Every view sees the box: the close-up ones fill more of the image than the far ones.
        let cover = |v: usize| views.view(v).iter().filter(|&&p| p > 0.0).count();
        for v in 0..25 {
            assert!(cover(v) > cover(v + 25) && cover(v + 25) > 0, "view {v}");
        }
    }

    #[test]
    fn bvh_agrees_with_brute_force() {
        let mesh = icosphere(Point3::new(0.2, 0.0, -0.1), 0.3, 2);
        let bvh = RayBvh::new(&mesh);
        let o = Point3::new(1.0, 0.5, 0.7);
        for k in 0..200 {
            let a = k as f64 * 0.1;
            let target = Point3::new(
                0.2 + 0.35 * a.cos(),
                0.35 * (1.3 * a).sin(),
                -0.1 + 0.3 * (0.7 * a).cos(),
            );
            let d = target - o;
            let brute = (0..mesh.faces.len())
                .filter_map(|f| {
                    let [a, b, c] = mesh.triangle(f).map(|p| [p.x as f32, p.y as f32, p.z as f32]);
                    hit(
                        &[a, sub(b, a), sub(c, a)],
                        &[o.x as f32, o.y as f32, o.z as f32],
                        &[d.x as f32, d.y as f32, d.z as f32],
                    )
                })
                .fold(f32::INFINITY, f32::min);
            let got = bvh.cast(&o, &d).map_or(f32::INFINITY, |t| t as f32);
            assert_eq!(got, brute);
        }
    }

    #[test]
    fn views_are_deterministic_and_normalised() {
        let mesh = icosphere(Point3::new(0.0, 0.0, 0.0), 0.05, 3);
        let a = render_views(&mesh, &ViewParams::default());
        let b = render_views(&mesh, &ViewParams::default());
        assert_eq!(a, b);
        assert_eq!(a.pixels.len(), NUM_VIEWS * VIEW_SIZE * VIEW_SIZE);
        assert!(a.pixels.iter().all(|p| (0.0..=1.0).contains(p)));
        // The sphere's near point, r in front of the centre, is at 0.5 + r / (2R) = 0.75.
        let c = a.view(0)[(VIEW_SIZE / 2) * VIEW_SIZE + VIEW_SIZE / 2];
        assert_relative_eq!(c, 0.75, epsilon = 5e-3);
        // Scale invariance: the same sphere ten times larger gives the same images.
        let big =
            TriMesh::new(mesh.vertices.iter().map(|p| p * 10.0).collect(), mesh.faces.clone());
        let c = render_views(&big, &ViewParams::default());
        for (x, y) in a.pixels.iter().zip(&c.pixels) {
            assert!((x - y).abs() < 1e-4);
        }
    }
}

//! A picture of an object with its grasps: the mesh ray-cast from a fixed oblique camera,
//! shaded light grey, with each grasp drawn as a jaw line and contact dots, best green to worst
//! red, as RGB PNG bytes.
//!
//! # Camera
//!
//! Let `c` be the centre of the mesh's bounding box. The camera looks at `c` from the direction
//! `(cos e cos a, cos e sin a, sin e)` with azimuth `a` ([`PictureOptions::azimuth_deg`], default
//! 35 degrees) and elevation `e` (default 25 degrees), with +z up on the image (+y when looking
//! straight up or down). It is perspective, with full field of view [`PictureOptions::fov_deg`]
//! across the image's shorter side, at the smallest distance that puts the box's eight corners,
//! and the ends of the grasps' jaw lines that lie near the box, inside the central
//! [`FRAME_FILL`] of the image. [`picture_camera`] gives this camera; [`PictureCamera`]
//! projects points with it.
//!
//! # Shading
//!
//! One ray per pixel gives a depth image; normals come from the depth image itself (the hit
//! points of neighbouring pixels, taking on each axis the side whose depth continues more
//! smoothly), so any ray caster that returns only a hit distance will do, such as `dexnet`'s
//! `RayBvh`. Shading is Lambert from a light above and left of the camera plus ambient, both
//! sides of every triangle alike. Pixels on the silhouette are supersampled 2x2 to smooth
//! the outline.
//!
//! # Grasps
//!
//! A grasp is drawn as the segment between its two contacts, extended by
//! [`PictureOptions::jaw_extension`] times its width past each, with a short jaw bar across each
//! end and a dot at each contact. Parts hidden behind the surface (the depth image is nearer
//! than them by more than a small tolerance) are drawn dashed and faint, a hidden contact as a
//! ring. Grasps are coloured by rank of score (higher is better): rank 1 green, through
//! orange, to the last red, or by score on a fixed scale ([`PictureOptions::score_range`], with
//! a colour bar in the legend); better grasps are drawn over worse ones. With
//! [`PictureOptions::finger`] each jaw is a finger pad drawn to scale at its contact, and
//! [`PictureOptions::auto_view`] picks the camera by [`best_view`]. A grasp whose contacts
//! are not finite or coincide is skipped. An optional legend, in the image corner that covers
//! the fewest object pixels, lists the best few ranks with their scores, and the worst.
//!
//! # Hands
//!
//! [`PictureOptions::hands`] draws gripper bodies: each [`HandMark`] is a list of boxes in its
//! own frame and the rigid pose that carries them into the mesh's frame. Every box face is
//! filled translucent (so the object and the grasps stay visible through it) and its edges are
//! stroked, solid in front of the surface and dashed behind it, under the grasps. The camera
//! also frames the box corners that lie within one and a half box diagonals of the object.
//! Without hands the picture is exactly as before.

use super::canvas::{self, Anchor, GLYPH_H, Line, Prim, text_width};
use super::{Rgb, VizError, check_size};
use crate::embed::render::RayBvh;

/// Fraction of the image (each way) that the framed points may fill.
pub const FRAME_FILL: f64 = 0.9;

/// A ray caster: what the picture needs of a mesh.
pub trait RayCast: Sync {
    /// The ray parameter `t > 0` of the nearest hit of the ray `origin + t dir` (`dir` of any
    /// length) with either side of any triangle; `None` for a miss. `stack` is scratch space
    /// the caller keeps between calls.
    fn cast(&self, origin: &[f64; 3], dir: &[f64; 3], stack: &mut Vec<u32>) -> Option<f64>;
}

impl RayCast for RayBvh {
    fn cast(&self, origin: &[f64; 3], dir: &[f64; 3], stack: &mut Vec<u32>) -> Option<f64> {
        self.cast_with(
            &crate::math::Point3::from(*origin),
            &crate::math::Vector3::from(*dir),
            stack,
        )
    }
}

/// One grasp to draw: the geometric fields of `dexnet`'s `GraspRecord`, plus a score. The
/// drawing uses only `contacts` and `score`; the rest is carried for callers.
#[derive(Clone, Debug, PartialEq)]
pub struct GraspMark {
    pub center: [f64; 3],
    /// Unit closing axis.
    pub axis: [f64; 3],
    /// Distance between the contacts.
    pub width: f64,
    pub contacts: [[f64; 3]; 2],
    /// Higher is better, e.g. the robust force-closure probability; NaN ranks last.
    pub score: f64,
}

impl GraspMark {
    /// A mark from two contacts: centre, axis and width follow.
    pub fn from_contacts(c1: [f64; 3], c2: [f64; 3], score: f64) -> GraspMark {
        let d = sub(c2, c1);
        let width = norm(d);
        let axis = if width > 0.0 { scale(d, 1.0 / width) } else { [1.0, 0.0, 0.0] };
        GraspMark { center: lerp(c1, c2, 0.5), axis, width, contacts: [c1, c2], score }
    }
}

/// A gripper body to draw: axis-aligned boxes in the hand's own frame, placed in the mesh's
/// frame by `p_mesh = origin + rotation p_hand` (`rotation` row-major, a proper rotation).
#[derive(Clone, Debug, PartialEq)]
pub struct HandMark {
    /// Each box as its `(min, max)` corners in the hand frame.
    pub boxes: Vec<([f64; 3], [f64; 3])>,
    pub rotation: [[f64; 3]; 3],
    pub origin: [f64; 3],
}

impl HandMark {
    /// The eight corners of box `b` in the mesh frame, corner `i` taking `max` on axis `k` when
    /// bit `k` of `i` is set.
    fn corners(&self, b: &([f64; 3], [f64; 3])) -> [[f64; 3]; 8] {
        std::array::from_fn(|i| {
            let p = [0, 1, 2].map(|k| if (i >> k) & 1 == 1 { b.1[k] } else { b.0[k] });
            add(self.origin, [0, 1, 2].map(|r| dot(self.rotation[r], p)))
        })
    }

    /// True when every number is finite.
    fn is_finite(&self) -> bool {
        self.origin
            .iter()
            .chain(self.rotation.iter().flatten())
            .chain(self.boxes.iter().flat_map(|(a, b)| a.iter().chain(b)))
            .all(|x| x.is_finite())
    }
}

/// How the picture is made.
#[derive(Clone, Debug, PartialEq)]
pub struct PictureOptions {
    pub width: u32,
    pub height: u32,
    /// Camera azimuth about +z from +x, degrees.
    pub azimuth_deg: f64,
    /// Camera elevation above the xy plane, degrees.
    pub elevation_deg: f64,
    /// Full field of view across the shorter image side, degrees (clamped to 1..170).
    pub fov_deg: f64,
    pub background: Rgb,
    pub object_color: Rgb,
    /// How far each jaw line reaches past its contacts, as a fraction of the grasp width.
    pub jaw_extension: f64,
    /// Draw a legend of the best grasps' ranks and scores in the top left corner.
    pub legend: bool,
    /// Colour scores on this fixed scale, `lo` red to `hi` green, with a colour bar in the
    /// legend (P_F: `(0, 1)`); `None`: colour by rank, best green to worst red.
    pub score_range: Option<(f64, f64)>,
    /// Draw each jaw as a finger pad of this width and thickness, in the mesh's units, at its
    /// contact (to scale with the object); `None`: a bar of 14 pixels across each jaw line end.
    pub finger: Option<(f64, f64)>,
    /// Ignore the azimuth and elevation and choose the view that shows the most of the object
    /// and its grasps ([`best_view`]).
    pub auto_view: bool,
    /// Gripper bodies drawn translucent under the grasps (see the module docs); none by default.
    pub hands: Vec<HandMark>,
}

impl Default for PictureOptions {
    fn default() -> Self {
        PictureOptions {
            width: 640,
            height: 480,
            azimuth_deg: 35.0,
            elevation_deg: 25.0,
            fov_deg: 30.0,
            background: Rgb::WHITE,
            object_color: Rgb(200, 200, 205),
            jaw_extension: 0.15,
            legend: true,
            score_range: None,
            finger: None,
            auto_view: false,
            hands: Vec::new(),
        }
    }
}

/// The picture's perspective camera (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PictureCamera {
    pub eye: [f64; 3],
    /// Unit vectors: image right, image up, and the viewing direction.
    pub right: [f64; 3],
    pub up: [f64; 3],
    pub forward: [f64; 3],
    /// Half extents of the image plane at unit depth.
    pub half_w: f64,
    pub half_h: f64,
    pub width: u32,
    pub height: u32,
}

impl PictureCamera {
    /// The camera framing the box `lo..hi` for `opts` (see the module docs).
    pub fn framing(lo: [f64; 3], hi: [f64; 3], opts: &PictureOptions) -> PictureCamera {
        PictureCamera::framing_points(lo, hi, &[], opts)
    }

    /// [`PictureCamera::framing`] that also fits the points `extra`.
    pub fn framing_points(
        lo: [f64; 3],
        hi: [f64; 3],
        extra: &[[f64; 3]],
        opts: &PictureOptions,
    ) -> PictureCamera {
        let c = lerp(lo, hi, 0.5);
        let diag = norm(sub(hi, lo));
        let diag = if diag > 0.0 && diag.is_finite() { diag } else { 1.0 };
        let fov = if opts.fov_deg.is_finite() { opts.fov_deg.clamp(1.0, 170.0) } else { 30.0 }
            .to_radians();
        let (az, el) = (
            finite_or(opts.azimuth_deg, 35.0).to_radians(),
            finite_or(opts.elevation_deg, 25.0).to_radians(),
        );
        let dir = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
        let forward = scale(dir, -1.0);
        let world_up = if el.cos().abs() < 1e-6 { [0.0, 1.0, 0.0] } else { [0.0, 0.0, 1.0] };
        let right = normalize(cross(forward, world_up));
        let up = cross(right, forward);
        let s = (fov / 2.0).tan();
        let (w, h) = (opts.width.max(1) as f64, opts.height.max(1) as f64);
        let (half_w, half_h) = if w >= h { (s * w / h, s) } else { (s, s * h / w) };
        // Point q (relative to c) is at depth dist + q.forward; it is in frame when its offsets
        // across, over that depth, are within the image's half extents times FRAME_FILL.
        let corners =
            (0..8).map(|i| [0, 1, 2].map(|k| if (i >> k) & 1 == 1 { hi[k] } else { lo[k] }));
        let mut dist = 0.1 * diag;
        for p in corners.chain(extra.iter().copied()).filter(|p| p.iter().all(|x| x.is_finite())) {
            let q = sub(p, c);
            let qf = dot(q, forward);
            let need = [
                dot(q, right).abs() / (half_w * FRAME_FILL) - qf,
                dot(q, up).abs() / (half_h * FRAME_FILL) - qf,
                0.05 * diag - qf,
            ];
            dist = need.iter().fold(dist, |d, &n| d.max(n));
        }
        PictureCamera {
            eye: add(c, scale(dir, dist)),
            right,
            up,
            forward,
            half_w,
            half_h,
            width: opts.width,
            height: opts.height,
        }
    }

    /// The ray through image point `(u, v)` (pixel units, `(0, 0)` the top left corner, pixel
    /// centres at half integers), scaled so its component along `forward` is 1: the ray
    /// parameter of a hit is its depth.
    pub fn ray(&self, u: f64, v: f64) -> [f64; 3] {
        let x = (2.0 * u / self.width as f64 - 1.0) * self.half_w;
        let y = (1.0 - 2.0 * v / self.height as f64) * self.half_h;
        add(self.forward, add(scale(self.right, x), scale(self.up, y)))
    }

    /// Image point `(u, v)` and depth of `p`; `None` when `p` is not in front of the camera.
    pub fn project(&self, p: [f64; 3]) -> Option<(f64, f64, f64)> {
        let q = sub(p, self.eye);
        let z = dot(q, self.forward);
        if z <= 1e-12 || !z.is_finite() {
            return None;
        }
        let x = dot(q, self.right) / z / self.half_w;
        let y = dot(q, self.up) / z / self.half_h;
        Some(((x + 1.0) * 0.5 * self.width as f64, (1.0 - y) * 0.5 * self.height as f64, z))
    }

    /// Size of one pixel at depth `z`, in world units.
    fn footprint(&self, z: f64) -> f64 {
        2.0 * self.half_h * z / self.height as f64
    }
}

/// Renders `grasps` on the mesh `vertices` / `faces` (faces index vertices; a face with an index
/// out of range or a non-finite corner is skipped) as an RGB PNG.
pub fn render_picture(
    vertices: &[[f64; 3]],
    faces: &[[u32; 3]],
    grasps: &[GraspMark],
    opts: &PictureOptions,
) -> Result<Vec<u8>, VizError> {
    check_size(opts.width, opts.height)?;
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    let mut kept = Vec::with_capacity(faces.len());
    for f in faces {
        let corners = f.map(|i| vertices.get(i as usize).copied());
        if let [Some(a), Some(b), Some(c)] = corners
            && [a, b, c]
                .iter()
                .all(|p| p.iter().all(|x| x.is_finite() && x.abs() < f32::MAX as f64))
        {
            kept.push(*f);
            for p in [a, b, c] {
                for k in 0..3 {
                    lo[k] = lo[k].min(p[k]);
                    hi[k] = hi[k].max(p[k]);
                }
            }
        }
    }
    if kept.is_empty() {
        return Err(VizError::Input("the mesh has no valid face".into()));
    }
    let mesh = crate::mesh::TriMesh::new(
        vertices.iter().map(|&p| crate::math::Point3::from(p)).collect(),
        kept,
    );
    let bvh = RayBvh::new(&mesh);
    render_picture_with(&bvh, (lo, hi), grasps, opts)
}

/// [`render_picture`] for any ray caster, framing the box `bounds = (lo, hi)`.
pub fn render_picture_with(
    caster: &dyn RayCast,
    bounds: ([f64; 3], [f64; 3]),
    grasps: &[GraspMark],
    opts: &PictureOptions,
) -> Result<Vec<u8>, VizError> {
    check_size(opts.width, opts.height)?;
    let (lo, hi) = bounds;
    if !lo.iter().chain(&hi).all(|x| x.is_finite()) || (0..3).any(|k| lo[k] > hi[k]) {
        return Err(VizError::Input("the bounding box is empty or not finite".into()));
    }
    let chosen;
    let opts = if opts.auto_view {
        let (azimuth_deg, elevation_deg) = best_view(caster, bounds, grasps, opts);
        chosen = PictureOptions { azimuth_deg, elevation_deg, auto_view: false, ..opts.clone() };
        &chosen
    } else {
        opts
    };
    let cam = picture_camera(bounds, grasps, opts);
    let size = norm(sub(hi, lo)).max(1e-12);
    let depth = depth_image(caster, &cam);
    let rgb = shade(caster, &cam, &depth, opts, size);
    let mut pm = canvas::pixmap(opts.width, opts.height, opts.background)?;
    for (px, c) in pm.pixels_mut().iter_mut().zip(rgb.chunks_exact(3)) {
        if let Some(p) = tiny_skia::PremultipliedColorU8::from_rgba(c[0], c[1], c[2], 255) {
            *px = p;
        }
    }
    let mut prims = hand_prims(&cam, &depth, &opts.hands, size);
    prims.extend(grasp_prims(&cam, &depth, grasps, opts, size));
    canvas::rasterize(&mut pm, &prims);
    canvas::pixmap_png(&pm)
}

/// The camera [`render_picture_with`] uses for `bounds` and `grasps`: it frames the box and
/// the jaw-line ends within one box diagonal of the box.
pub fn picture_camera(
    bounds: ([f64; 3], [f64; 3]),
    grasps: &[GraspMark],
    opts: &PictureOptions,
) -> PictureCamera {
    let (lo, hi) = bounds;
    let (c, diag) = (lerp(lo, hi, 0.5), norm(sub(hi, lo)));
    let corners = opts
        .hands
        .iter()
        .filter(|h| h.is_finite())
        .flat_map(|h| h.boxes.iter().flat_map(|b| h.corners(b)));
    let ends: Vec<[f64; 3]> = grasps
        .iter()
        .filter_map(|g| jaw_ends(g, opts))
        .flat_map(|(a, b)| [a, b])
        .chain(corners)
        .filter(|p| norm(sub(*p, c)) <= 1.5 * diag)
        .collect();
    PictureCamera::framing_points(lo, hi, &ends, opts)
}

/// The azimuth and elevation (degrees) among 8 x 4 candidates (every 45 degrees around, 10 to
/// 70 degrees up) that show the most: the visible surface area (each pixel's footprint over
/// the cosine between the view ray and the surface, from a small depth image) as a fraction of
/// the best candidate's, plus half the fraction of grasp contacts in sight. Ties go to the
/// first candidate, so the choice is deterministic.
pub fn best_view(
    caster: &dyn RayCast,
    bounds: ([f64; 3], [f64; 3]),
    grasps: &[GraspMark],
    opts: &PictureOptions,
) -> (f64, f64) {
    let small = PictureOptions { width: 96, height: 72, auto_view: false, ..opts.clone() };
    let size = norm(sub(bounds.1, bounds.0)).max(1e-12);
    let contacts: Vec<[f64; 3]> = grasps
        .iter()
        .flat_map(|g| g.contacts)
        .filter(|p| p.iter().all(|x| x.is_finite()))
        .collect();
    let mut scored = Vec::new();
    for el in [10.0, 30.0, 50.0, 70.0] {
        for k in 0..8 {
            let az = 45.0 * k as f64;
            let o = PictureOptions { azimuth_deg: az, elevation_deg: el, ..small.clone() };
            let cam = picture_camera(bounds, grasps, &o);
            let depth = depth_image(caster, &cam);
            let (w, h) = (cam.width as usize, cam.height as usize);
            let point = |u: usize, v: usize| -> Option<[f64; 3]> {
                let z = *depth.get(v * w + u)?;
                z.is_finite()
                    .then(|| add(cam.eye, scale(cam.ray(u as f64 + 0.5, v as f64 + 0.5), z)))
            };
            let mut area = 0.0;
            for v in 0..h {
                for u in 0..w {
                    let Some(p) = point(u, v) else { continue };
                    let z = depth[v * w + u];
                    let px = cam.footprint(z);
                    let mut cos = 1.0;
                    if let (Some(pu), Some(pv)) = (point(u + 1, v), point(u, v + 1)) {
                        let (du, dv) = (sub(pu, p), sub(pv, p));
                        if norm(du) < 4.0 * px && norm(dv) < 4.0 * px {
                            let n = normalize(cross(du, dv));
                            let ray = normalize(cam.ray(u as f64 + 0.5, v as f64 + 0.5));
                            let c = dot(n, ray).abs();
                            if c.is_finite() {
                                cos = c.max(0.2);
                            }
                        }
                    }
                    area += px * px / cos;
                }
            }
            let seen = contacts
                .iter()
                .filter(|&&c| {
                    cam.project(c).is_some_and(|(u, v, z)| {
                        u >= 0.0
                            && v >= 0.0
                            && (u as usize) < w
                            && (v as usize) < h
                            && z <= depth[v as usize * w + u as usize] + 0.02 * size
                    })
                })
                .count();
            let seen = if contacts.is_empty() { 0.0 } else { seen as f64 / contacts.len() as f64 };
            scored.push((az, el, area, seen));
        }
    }
    let best_area = scored.iter().map(|s| s.2).fold(0.0, f64::max).max(1e-300);
    let mut best = (finite_or(opts.azimuth_deg, 35.0), finite_or(opts.elevation_deg, 25.0));
    let mut best_score = f64::NEG_INFINITY;
    for (az, el, area, seen) in scored {
        let s = area / best_area + 0.5 * seen;
        if s > best_score + 1e-12 {
            best_score = s;
            best = (az, el);
        }
    }
    best
}

/// The ends of a grasp's jaw line, `None` for a grasp that is not drawn.
fn jaw_ends(g: &GraspMark, opts: &PictureOptions) -> Option<([f64; 3], [f64; 3])> {
    let [c1, c2] = g.contacts;
    let d = sub(c2, c1);
    let len = norm(d);
    if len.is_nan()
        || len <= 0.0
        || !len.is_finite()
        || !c1.iter().chain(&c2).all(|x| x.is_finite())
    {
        return None;
    }
    let a = scale(d, 1.0 / len);
    let ext = finite_or(opts.jaw_extension, 0.15).clamp(0.0, 10.0) * len;
    Some((sub(c1, scale(a, ext)), add(c2, scale(a, ext))))
}

/// Depth (ray parameter with unit forward component) per pixel, row-major, INFINITY for a miss;
/// rows are split over the available cores.
fn depth_image(caster: &dyn RayCast, cam: &PictureCamera) -> Vec<f64> {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let mut depth = vec![f64::INFINITY; w * h];
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).clamp(1, 16);
    let rows_per = h.div_ceil(threads).max(1);
    std::thread::scope(|s| {
        for (chunk_i, chunk) in depth.chunks_mut(rows_per * w).enumerate() {
            s.spawn(move || {
                let mut stack = Vec::with_capacity(64);
                for (k, z) in chunk.iter_mut().enumerate() {
                    let (v, u) = (chunk_i * rows_per + k / w, k % w);
                    let d = cam.ray(u as f64 + 0.5, v as f64 + 0.5);
                    *z = caster.cast(&cam.eye, &d, &mut stack).unwrap_or(f64::INFINITY);
                }
            });
        }
    });
    depth
}

/// The shaded RGB image.
fn shade(
    caster: &dyn RayCast,
    cam: &PictureCamera,
    depth: &[f64],
    opts: &PictureOptions,
    size: f64,
) -> Vec<u8> {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let at = |u: isize, v: isize| -> Option<f64> {
        if u < 0 || v < 0 || u >= w as isize || v >= h as isize {
            return None;
        }
        let z = depth[v as usize * w + u as usize];
        z.is_finite().then_some(z)
    };
    let point = |u: isize, v: isize, z: f64| {
        add(cam.eye, scale(cam.ray(u as f64 + 0.5, v as f64 + 0.5), z))
    };
    // Neighbours across a depth step larger than this are another surface.
    let jump = 0.05 * size;
    // Light from above left of the camera, and a weak fill from the right.
    let key =
        normalize(add(scale(cam.forward, -1.0), add(scale(cam.up, 0.7), scale(cam.right, -0.5))));
    let fill = normalize(add(scale(cam.forward, -1.0), scale(cam.right, 0.8)));
    let base = opts.object_color;
    let bg = opts.background;
    let mut shades = vec![None::<[f64; 3]>; w * h];
    for v in 0..h as isize {
        for u in 0..w as isize {
            let Some(z) = at(u, v) else { continue };
            let p = point(u, v, z);
            // One-sided difference along (du, dv): the side whose depth continues the curve
            // better (second difference), or the only side there is.
            let diff = |du: isize, dv: isize| -> Option<[f64; 3]> {
                let near =
                    |s: isize| at(u + s * du, v + s * dv).filter(|&zn| (zn - z).abs() < jump);
                let (zp, zm) = (near(1), near(-1));
                let err = |s: isize, zn: f64| match at(u + 2 * s * du, v + 2 * s * dv) {
                    Some(z2) => (2.0 * zn - z2 - z).abs(),
                    None => (zn - z).abs(),
                };
                let side = match (zp, zm) {
                    (Some(a), Some(b)) => {
                        if err(1, a) <= err(-1, b) {
                            1
                        } else {
                            -1
                        }
                    }
                    (Some(_), None) => 1,
                    (None, Some(_)) => -1,
                    (None, None) => return None,
                };
                let zn = if side == 1 { zp? } else { zm? };
                let q = point(u + side * du, v + side * dv, zn);
                Some(scale(sub(q, p), side as f64))
            };
            let view = cam.ray(u as f64 + 0.5, v as f64 + 0.5);
            let n = match (diff(1, 0), diff(0, 1)) {
                (Some(dx), Some(dy)) => normalize(cross(dx, dy)),
                _ => [f64::NAN; 3],
            };
            let n = if n.iter().all(|c| c.is_finite()) { n } else { normalize(scale(view, -1.0)) };
            let n = if dot(n, view) > 0.0 { scale(n, -1.0) } else { n };
            let l = 0.32 + 0.62 * dot(n, key).max(0.0) + 0.14 * dot(n, fill).max(0.0);
            shades[v as usize * w + u as usize] = Some(
                [base.0 as f64 * l, base.1 as f64 * l, base.2 as f64 * l].map(|c| c.min(255.0)),
            );
        }
    }
    let mut rgb = vec![0u8; w * h * 3];
    let bgf = [bg.0 as f64, bg.1 as f64, bg.2 as f64];
    let mut stack = Vec::with_capacity(64);
    for v in 0..h {
        for u in 0..w {
            let i = v * w + u;
            let hit = shades[i].is_some();
            let nb = [(u.wrapping_sub(1), v), (u + 1, v), (u, v.wrapping_sub(1)), (u, v + 1)];
            let nbs = || {
                nb.iter().filter(|&&(x, y)| x < w && y < h).filter_map(|&(x, y)| shades[y * w + x])
            };
            let edge =
                nb.iter().any(|&(x, y)| x < w && y < h && shades[y * w + x].is_some() != hit);
            let c = if edge {
                // Silhouette: blend by the covered fraction of a 2x2 supersample.
                let covered = [(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)]
                    .iter()
                    .filter(|&&(a, b)| {
                        caster
                            .cast(&cam.eye, &cam.ray(u as f64 + a, v as f64 + b), &mut stack)
                            .is_some()
                    })
                    .count();
                let obj = shades[i].unwrap_or_else(|| {
                    let k = nbs().count().max(1) as f64;
                    nbs().fold([0.0; 3], add).map(|c| c / k)
                });
                // Darken the outline a little so the object reads against a light background.
                let obj = obj.map(|c| c * 0.8);
                let f = covered as f64 / 4.0;
                [0, 1, 2].map(|k| obj[k] * f + bgf[k] * (1.0 - f))
            } else {
                shades[i].unwrap_or(bgf)
            };
            for k in 0..3 {
                rgb[i * 3 + k] = c[k].round().clamp(0.0, 255.0) as u8;
            }
        }
    }
    rgb
}

/// Green (best) through orange to red (worst), for `t` in 0..1.
fn ramp(t: f64) -> Rgb {
    let (g, o, r) = (Rgb(20, 170, 60), Rgb(245, 160, 0), Rgb(215, 35, 30));
    if t <= 0.5 { g.lerp(o, t * 2.0) } else { o.lerp(r, t * 2.0 - 1.0) }
}

/// The projected segments `segs`, split into image polylines in front of the surface and
/// behind it (each at least two points; a run ends at the sample where visibility changes, so
/// the parts meet).
#[allow(clippy::type_complexity)]
fn split_by_visibility(
    cam: &PictureCamera,
    segs: &[([f64; 3], [f64; 3])],
    visible: &dyn Fn([f64; 3]) -> bool,
) -> (Vec<Vec<(f64, f64)>>, Vec<Vec<(f64, f64)>>) {
    let (mut shown, mut hidden) = (Vec::new(), Vec::new());
    for &(p, q) in segs {
        let (Some(pp), Some(qq)) = (cam.project(p), cam.project(q)) else { continue };
        let steps = ((pp.0 - qq.0).hypot(pp.1 - qq.1) / 2.0).ceil().clamp(2.0, 4000.0) as usize;
        let mut run: Vec<(f64, f64)> = Vec::new();
        let mut run_vis = None;
        for k in 0..=steps {
            let x = lerp(p, q, k as f64 / steps as f64);
            let Some((u, v, _)) = cam.project(x) else { continue };
            let vis = visible(x);
            if run_vis.is_some_and(|r| r != vis) {
                // Close the run at this sample so the two parts meet.
                run.push((u, v));
                let done = std::mem::take(&mut run);
                if run_vis == Some(true) { shown.push(done) } else { hidden.push(done) }
            }
            run_vis = Some(vis);
            run.push((u, v));
        }
        if run.len() >= 2 {
            if run_vis == Some(true) { shown.push(run) } else { hidden.push(run) }
        }
    }
    (shown, hidden)
}

/// Visible: in front of the depth image, give or take a tolerance for the surface itself.
fn is_visible(cam: &PictureCamera, depth: &[f64], size: f64, p: [f64; 3]) -> bool {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let Some((u, v, z)) = cam.project(p) else { return false };
    if u < 0.0 || v < 0.0 || u >= w as f64 || v >= h as f64 {
        return true;
    }
    let zb = depth[v as usize * w + u as usize];
    z <= zb + 0.01 * size + 3.0 * cam.footprint(z)
}

/// Fill and stroke primitives for the hands: translucent faces, edges solid where in front of
/// the surface and dashed behind it.
fn hand_prims(cam: &PictureCamera, depth: &[f64], hands: &[HandMark], size: f64) -> Vec<Prim> {
    const FILL: Rgb = Rgb(70, 110, 190);
    const EDGE: Rgb = Rgb(25, 45, 110);
    // The faces of a box as corner indices (bit k of an index: max on axis k), in cycle order.
    const FACES: [[usize; 4]; 6] =
        [[0, 2, 6, 4], [1, 3, 7, 5], [0, 1, 5, 4], [2, 3, 7, 6], [0, 1, 3, 2], [4, 5, 7, 6]];
    let visible = |p: [f64; 3]| is_visible(cam, depth, size, p);
    let mut prims = Vec::new();
    for hand in hands.iter().filter(|h| h.is_finite()) {
        let mut polygons = Vec::new();
        let mut edges = Vec::new();
        for b in &hand.boxes {
            let c = hand.corners(b);
            for f in FACES {
                let poly: Option<Vec<(f64, f64)>> =
                    f.iter().map(|&i| cam.project(c[i]).map(|(u, v, _)| (u, v))).collect();
                // The faces go in one polygon each, so overlapping faces do not cancel out.
                if let Some(poly) = poly {
                    polygons.push(poly);
                }
            }
            for i in 0..8usize {
                for k in 0..3 {
                    if (i >> k) & 1 == 0 {
                        edges.push((c[i], c[i | 1 << k]));
                    }
                }
            }
        }
        for poly in polygons {
            prims.push(Prim::Fill {
                polygons: vec![poly],
                color: FILL,
                opacity: 0.12,
                clip: None,
                class: "",
            });
        }
        let (shown, hidden) = split_by_visibility(cam, &edges, &visible);
        let line = |subpaths, width, opacity, dash| {
            Prim::Line(Line { subpaths, color: EDGE, width, opacity, dash, clip: None, class: "" })
        };
        prims.push(line(hidden, 1.0, 0.45, Some((4.0, 3.0))));
        prims.push(line(shown, 1.4, 0.9, None));
    }
    prims
}

/// Stroke primitives for the grasps, hidden parts dashed.
fn grasp_prims(
    cam: &PictureCamera,
    depth: &[f64],
    grasps: &[GraspMark],
    opts: &PictureOptions,
    size: f64,
) -> Vec<Prim> {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let visible = |p: [f64; 3]| is_visible(cam, depth, size, p);
    let valid = |g: &GraspMark| {
        jaw_ends(g, opts).is_some_and(|_| norm(sub(g.contacts[1], g.contacts[0])) > 1e-9 * size)
    };
    let mut order: Vec<usize> = (0..grasps.len()).filter(|&i| valid(&grasps[i])).collect();
    let key = |i: usize| if grasps[i].score.is_nan() { f64::NEG_INFINITY } else { grasps[i].score };
    order.sort_by(|&a, &b| key(b).total_cmp(&key(a)).then(a.cmp(&b)));
    let n = order.len();
    let mut prims = Vec::new();
    // Worst first, so the best are on top.
    for (rank, &gi) in order.iter().enumerate().rev() {
        let g = &grasps[gi];
        let color = grasp_color(opts, rank, n, g.score);
        let [c1, c2] = g.contacts;
        let a = normalize(sub(c2, c1));
        let Some((e1, e2)) = jaw_ends(g, opts) else { continue };
        let mut segs = vec![(e1, e2)];
        match opts.finger {
            // A finger pad at each contact, to scale: `pad` across the jaw line (perpendicular
            // to it and to the view ray), `thick` outward along it.
            Some((pad, thick))
                if pad > 0.0 && thick >= 0.0 && pad.is_finite() && thick.is_finite() =>
            {
                for (c, out) in [(c1, scale(a, -1.0)), (c2, a)] {
                    let b = normalize(cross(a, sub(c, cam.eye)));
                    if !b.iter().all(|x| x.is_finite()) {
                        continue;
                    }
                    let p0 = add(c, scale(b, pad / 2.0));
                    let p1 = sub(c, scale(b, pad / 2.0));
                    let (p2, p3) = (add(p1, scale(out, thick)), add(p0, scale(out, thick)));
                    segs.extend([(p0, p1), (p1, p2), (p2, p3), (p3, p0)]);
                }
            }
            _ => {
                for e in [e1, e2] {
                    // A bar across the jaw line, perpendicular to it and to the view ray, 14 px.
                    let b = normalize(cross(a, sub(e, cam.eye)));
                    if let Some((_, _, z)) = cam.project(e)
                        && b.iter().all(|x| x.is_finite())
                    {
                        let half = 7.0 * cam.footprint(z);
                        segs.push((sub(e, scale(b, half)), add(e, scale(b, half))));
                    }
                }
            }
        }
        let (shown, hidden) = split_by_visibility(cam, &segs, &visible);
        let line = |subpaths, color, width, opacity, dash| {
            Prim::Line(Line { subpaths, color, width, opacity, dash, clip: None, class: "" })
        };
        prims.push(line(hidden, color, 1.6, 0.7, Some((5.0, 4.0))));
        prims.push(line(shown.clone(), Rgb(20, 20, 20), 4.5, 0.45, None));
        prims.push(line(shown, color, 2.6, 1.0, None));
        for c in [c1, c2] {
            let Some((u, v, _)) = cam.project(c) else { continue };
            if visible(c) {
                prims.push(Prim::Circle {
                    cx: u,
                    cy: v,
                    r: 4.0,
                    fill: Some((color, 1.0)),
                    stroke: Some((Rgb(20, 20, 20), 1.2, 0.8)),
                });
            } else {
                prims.push(Prim::Circle {
                    cx: u,
                    cy: v,
                    r: 3.5,
                    fill: None,
                    stroke: Some((color, 1.4, 0.8)),
                });
            }
        }
    }
    if opts.legend && n > 0 {
        prims.extend(legend(grasps, &order, depth, (w, h), opts));
    }
    prims
}

/// The colour of the grasp of `rank` (0 best) among `n`, with `score`.
fn grasp_color(opts: &PictureOptions, rank: usize, n: usize, score: f64) -> Rgb {
    match opts.score_range {
        Some((lo, hi)) if hi > lo && score.is_finite() => {
            ramp(1.0 - ((score - lo) / (hi - lo)).clamp(0.0, 1.0))
        }
        Some(_) => Rgb(120, 120, 120),
        None => ramp(if n > 1 { rank as f64 / (n - 1) as f64 } else { 0.0 }),
    }
}

/// A box listing the best grasps' ranks and scores (and the worst), in the image corner that
/// covers the fewest object pixels.
fn legend(
    grasps: &[GraspMark],
    order: &[usize],
    depth: &[f64],
    (w, h): (usize, usize),
    opts: &PictureOptions,
) -> Vec<Prim> {
    const MAX_ROWS: usize = 7;
    let n = order.len();
    let row = GLYPH_H + 2.0;
    let color = |rank: usize| grasp_color(opts, rank, n, grasps[order[rank]].score);
    let entry = |rank: usize| {
        (Some(color(rank)), format!("#{} {:.3}", rank + 1, grasps[order[rank]].score))
    };
    let mut rows: Vec<(Option<Rgb>, String)> = Vec::new();
    if n <= MAX_ROWS {
        rows.extend((0..n).map(entry));
    } else {
        rows.extend((0..MAX_ROWS - 2).map(entry));
        rows.push((None, "...".into()));
        rows.push(entry(n - 1));
    }
    let head = match opts.score_range {
        Some(_) => format!("{n} grasp{}, P_F", if n == 1 { "" } else { "s" }),
        None => format!("{n} grasp{} by score", if n == 1 { "" } else { "s" }),
    };
    // With a fixed scale, a colour bar from lo to hi under the rows.
    let bar = opts.score_range.filter(|(lo, hi)| hi > lo);
    if let Some((lo, hi)) = bar {
        rows.push((None, String::new()));
        rows.push((None, format!("{lo:.1}{:>9}{hi:.1}", "")));
    }
    let tw = rows
        .iter()
        .map(|(_, t)| text_width(t) + 20.0)
        .chain([text_width(&head)])
        .fold(0.0, f64::max);
    let (bw, bh) = ((tw + 12.0).round(), ((rows.len() + 1) as f64 * row + 8.0).round());
    if bw + 16.0 > w as f64 || bh + 16.0 > h as f64 {
        return Vec::new();
    }
    let corners = [
        (8.0, 8.0),
        (w as f64 - 8.0 - bw, 8.0),
        (8.0, h as f64 - 8.0 - bh),
        (w as f64 - 8.0 - bw, h as f64 - 8.0 - bh),
    ];
    let covered = |&(x0, y0): &(f64, f64)| {
        let (x0, y0) = (x0 as usize, y0 as usize);
        (y0..y0 + bh as usize)
            .flat_map(|y| (x0..x0 + bw as usize).map(move |x| (x, y)))
            .filter(|&(x, y)| depth[y * w + x].is_finite())
            .count()
    };
    let (x0, y0) = corners.iter().copied().min_by_key(covered).unwrap_or(corners[0]);
    let (x0, y0) = (x0 + 0.5, y0 + 0.5);
    let text = Rgb(30, 30, 30);
    let mut prims = vec![
        Prim::Fill {
            polygons: vec![vec![(x0, y0), (x0 + bw, y0), (x0 + bw, y0 + bh), (x0, y0 + bh)]],
            color: Rgb::WHITE,
            opacity: 0.85,
            clip: None,
            class: "",
        },
        Prim::Rect {
            x: x0,
            y: y0,
            w: bw,
            h: bh,
            fill: None,
            stroke: Some((Rgb(190, 190, 190), 1.0)),
        },
        Prim::text(x0 + 6.0, y0 + 4.0 + row / 2.0, head, Anchor::Start, text),
    ];
    let rows_len = rows.len();
    for (i, (c, t)) in rows.into_iter().enumerate() {
        let y = y0 + 4.0 + (i as f64 + 1.5) * row;
        if let Some(c) = c {
            prims.push(Prim::segment((x0 + 6.0, y), (x0 + 20.0, y), c, 3.0));
        }
        prims.push(Prim::text(x0 + 26.0, y, t, Anchor::Start, text));
    }
    if let Some((lo, hi)) = bar {
        // The colour bar fills the row above the lo/hi labels, lo at the left.
        let y = y0 + 4.0 + (rows_len as f64 - 0.5) * row;
        let (xa, xb) = (x0 + 26.0, x0 + 26.0 + text_width(&format!("{lo:.1}{:>9}{hi:.1}", "")));
        let steps = 24;
        for k in 0..steps {
            let t = (k as f64 + 0.5) / steps as f64;
            let xs = xa + (xb - xa) * k as f64 / steps as f64;
            let xe = xa + (xb - xa) * (k + 1) as f64 / steps as f64;
            prims.push(Prim::segment((xs, y), (xe, y), ramp(1.0 - t), GLYPH_H * 0.8));
        }
    }
    prims
}

fn finite_or(v: f64, d: f64) -> f64 {
    if v.is_finite() { v } else { d }
}
fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn scale(a: [f64; 3], s: f64) -> [f64; 3] {
    a.map(|c| c * s)
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}
/// Unit vector along `a`; NaN components for a zero vector.
fn normalize(a: [f64; 3]) -> [f64; 3] {
    scale(a, 1.0 / norm(a))
}
fn lerp(a: [f64; 3], b: [f64; 3], t: f64) -> [f64; 3] {
    add(a, scale(sub(b, a), t))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::viz::canvas::tests::decode_rgb;

    /// The unit cube `[0, 1]^3`, outward-wound.
    pub(crate) fn cube() -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
        let m = crate::sdf::testmesh::subdivided_box([0.0; 3], [1.0; 3], 1);
        (m.vertices.iter().map(|p| [p.x, p.y, p.z]).collect(), m.faces)
    }

    fn pixel(rgb: &[u8], w: u32, (u, v): (f64, f64)) -> [u8; 3] {
        let i = (v as usize * w as usize + u as usize) * 3;
        [rgb[i], rgb[i + 1], rgb[i + 2]]
    }

    #[test]
    fn cube_fills_the_centre_and_leaves_the_corners() {
        let (v, f) = cube();
        let opts = PictureOptions { legend: false, ..PictureOptions::default() };
        let (w, h, rgb) = decode_rgb(&render_picture(&v, &f, &[], &opts).unwrap());
        assert_eq!((w, h), (640, 480));
        let px = |p| pixel(&rgb, w, p);
        let centre = px((320.0, 240.0));
        assert!(
            centre != [255, 255, 255] && centre[0].abs_diff(centre[1]) < 12,
            "grey object {centre:?}"
        );
        for c in
            [(0.0, 0.0), (639.0, 0.0), (0.0, 479.0), (639.0, 479.0), (20.0, 240.0), (620.0, 240.0)]
        {
            assert_eq!(px(c), [255, 255, 255], "background at {c:?}");
        }
        // The camera projects the cube's corners where it sees them: just outside the extreme
        // corners of the silhouette is background, just inside is object.
        let cam = PictureCamera::framing([0.0; 3], [1.0; 3], &opts);
        let corners: Vec<(f64, f64)> =
            v.iter().map(|&p| cam.project(p).map(|(u, v, _)| (u, v)).unwrap()).collect();
        let (cu, cv) = cam.project([0.5; 3]).map(|(u, v, _)| (u, v)).unwrap();
        let extreme = |k: fn(&(f64, f64)) -> f64| {
            corners.iter().copied().max_by(|a, b| k(a).total_cmp(&k(b))).unwrap()
        };
        for c in [extreme(|c| c.0), extreme(|c| -c.0), extreme(|c| c.1), extreme(|c| -c.1)] {
            let (du, dv) = (c.0 - cu, c.1 - cv);
            let l = du.hypot(dv);
            assert_eq!(
                px((c.0 + 4.0 * du / l, c.1 + 4.0 * dv / l)),
                [255, 255, 255],
                "outside corner {c:?}"
            );
            assert_ne!(
                px((c.0 - 4.0 * du / l, c.1 - 4.0 * dv / l)),
                [255, 255, 255],
                "inside corner {c:?}"
            );
        }
        // Lambert shading: the three visible faces differ in brightness.
        let faces = [[0.5, 0.5, 1.0], [1.0, 0.5, 0.5], [0.5, 1.0, 0.5]].map(|p| {
            let (u, v, _) = cam.project(p).unwrap();
            px((u, v))[0]
        });
        assert!(faces[0] != faces[1] && faces[1] != faces[2] && faces[0] != faces[2], "{faces:?}");
    }

    #[test]
    fn grasp_lines_are_coloured_and_hidden_parts_dimmer() {
        let (v, f) = cube();
        let opts = PictureOptions { legend: false, ..PictureOptions::default() };
        // Best grasp across the top face (visible), worse one through the cube along y.
        let best = GraspMark::from_contacts([0.0, 0.5, 0.9], [1.0, 0.5, 0.9], 0.9);
        let worse = GraspMark::from_contacts([0.3, 0.0, 0.3], [0.3, 1.0, 0.3], 0.2);
        let grasps = [worse, best];
        let (w, _, rgb) = decode_rgb(&render_picture(&v, &f, &grasps, &opts).unwrap());
        let cam = picture_camera(([0.0; 3], [1.0; 3]), &grasps, &opts);
        // Past the +x contact the jaw line is in the open air and fully visible: green.
        let (u, vv, _) = cam.project([1.08, 0.5, 0.9]).unwrap();
        let p = pixel(&rgb, w, (u, vv));
        assert!(p[1] > 120 && p[0] < 100 && p[2] < 120, "green jaw line, got {p:?}");
        // The worst grasp is red where it leaves the cube at y = 1 (near side).
        let (u, vv, _) = cam.project([0.3, 1.08, 0.3]).unwrap();
        let p = pixel(&rgb, w, (u, vv));
        assert!(p[0] > 150 && p[1] < 100, "red jaw line, got {p:?}");
        // Its far end, behind the cube, is not drawn solid: the pixel is object grey or a
        // faint dash, never full red.
        let (u, vv, _) = cam.project([0.3, -0.08, 0.3]).unwrap();
        let p = pixel(&rgb, w, (u, vv));
        assert!(!(p[0] > 190 && p[1] < 60), "hidden part drawn solid: {p:?}");
    }

    #[test]
    fn bad_input_is_refused_or_skipped() {
        let (v, f) = cube();
        let opts = PictureOptions::default();
        for (w, h) in [(0, 10), (10, 0), (20_000, 10)] {
            let o = PictureOptions { width: w, height: h, ..opts.clone() };
            assert!(matches!(render_picture(&v, &f, &[], &o), Err(VizError::ImageSize { .. })));
        }
        assert!(render_picture(&v, &[], &[], &opts).is_err());
        assert!(render_picture(&[], &[[0, 1, 2]], &[], &opts).is_err());
        let nan = GraspMark::from_contacts([f64::NAN, 0.0, 0.0], [1.0, 0.0, 0.0], 1.0);
        let same = GraspMark::from_contacts([0.5; 3], [0.5; 3], f64::NAN);
        let far = GraspMark::from_contacts([-1e9, 0.5, 0.5], [1e9, 0.5, 0.5], f64::NAN);
        let odd = PictureOptions {
            fov_deg: f64::NAN,
            jaw_extension: f64::INFINITY,
            width: 7,
            height: 3,
            ..opts
        };
        let png = render_picture(&v, &f, &[nan, same, far], &odd).unwrap();
        assert_eq!(decode_rgb(&png).0, 7);
        // A box that is a point still frames.
        let tri = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]];
        assert!(render_picture(&tri, &[[0, 1, 2]], &[], &PictureOptions::default()).is_ok());
    }

    /// An exact unit sphere at the origin, as any caster other than the BVH.
    struct Sphere;
    impl RayCast for Sphere {
        fn cast(&self, o: &[f64; 3], d: &[f64; 3], _: &mut Vec<u32>) -> Option<f64> {
            let (a, b, c) = (dot(*d, *d), 2.0 * dot(*o, *d), dot(*o, *o) - 1.0);
            let disc = b * b - 4.0 * a * c;
            let t = (-b - disc.sqrt()) / (2.0 * a);
            (disc >= 0.0 && t > 0.0).then_some(t)
        }
    }

    #[test]
    fn any_ray_caster_will_do() {
        let opts =
            PictureOptions { width: 200, height: 200, legend: true, ..PictureOptions::default() };
        let g = GraspMark::from_contacts([-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], 0.5);
        let png = render_picture_with(&Sphere, ([-1.0; 3], [1.0; 3]), &[g], &opts).unwrap();
        let (w, h, rgb) = decode_rgb(&png);
        assert_eq!((w, h), (200, 200));
        // Above the jaw line, which crosses the middle.
        let centre = pixel(&rgb, w, (100.0, 70.0));
        assert!(
            centre[0] < 255 && centre[0] > 60 && centre[0].abs_diff(centre[2]) < 12,
            "{centre:?}"
        );
        // Shading is smooth over the sphere: neighbouring pixels differ little.
        let next = pixel(&rgb, w, (101.0, 71.0));
        assert!(centre[0].abs_diff(next[0]) <= 4, "{centre:?} {next:?}");
        assert_eq!(pixel(&rgb, w, (199.0, 199.0)), [255, 255, 255]);
        assert!(render_picture_with(&Sphere, ([1.0; 3], [-1.0; 3]), &[], &opts).is_err());
    }

    #[test]
    fn a_fixed_scale_colours_alike_scores_alike() {
        let opts = PictureOptions { score_range: Some((0.0, 1.0)), ..PictureOptions::default() };
        // Ranks 1 and 10 of P_F 0.928 and 0.902 look alike; 0 is red and 1 green.
        let (a, b) = (grasp_color(&opts, 0, 10, 0.928), grasp_color(&opts, 9, 10, 0.902));
        let diff = (a.0 as i32 - b.0 as i32).abs() + (a.1 as i32 - b.1 as i32).abs();
        assert!(diff < 30, "{a:?} {b:?}");
        assert_eq!(grasp_color(&opts, 0, 2, 1.0), ramp(0.0));
        assert_eq!(grasp_color(&opts, 1, 2, 0.0), ramp(1.0));
        let by_rank = PictureOptions::default();
        assert_eq!(grasp_color(&by_rank, 9, 10, 0.902), ramp(1.0));
    }

    #[test]
    fn the_chosen_view_looks_into_an_open_box() {
        // A unit box without its top (+z) face: the most surface shows from above.
        let closed = crate::sdf::testmesh::subdivided_box([0.0; 3], [1.0; 3], 1);
        let open: Vec<[u32; 3]> = closed
            .faces
            .iter()
            .copied()
            .filter(|f| !f.iter().all(|&i| closed.vertices[i as usize].z == 1.0))
            .collect();
        assert_eq!(open.len(), 10);
        let mesh = crate::mesh::TriMesh::new(closed.vertices.clone(), open);
        let bvh = RayBvh::new(&mesh);
        let (_, el) = best_view(&bvh, ([0.0; 3], [1.0; 3]), &[], &PictureOptions::default());
        assert!(el >= 50.0, "elevation {el}");
    }

    #[test]
    fn hands_are_translucent_boxes_and_absent_hands_change_nothing() {
        let (v, f) = cube();
        let base = PictureOptions { legend: false, ..PictureOptions::default() };
        let g = GraspMark::from_contacts([0.0, 0.5, 0.9], [1.0, 0.5, 0.9], 0.9);
        let plain = render_picture(&v, &f, std::slice::from_ref(&g), &base).unwrap();
        let none = PictureOptions { hands: Vec::new(), ..base.clone() };
        assert_eq!(render_picture(&v, &f, std::slice::from_ref(&g), &none).unwrap(), plain);
        // A slab of a hand above the cube (z from 1.2 to 1.4), in a frame turned about z.
        let (c, s) = (0.6f64.cos(), 0.6f64.sin());
        let hand = HandMark {
            boxes: vec![([-0.3, -0.2, 0.0], [0.3, 0.2, 0.2])],
            rotation: [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]],
            origin: [0.5, 0.5, 1.2],
        };
        let opts = PictureOptions { hands: vec![hand.clone()], ..base.clone() };
        let png = render_picture(&v, &f, std::slice::from_ref(&g), &opts).unwrap();
        let (w, _, rgb) = decode_rgb(&png);
        let cam = picture_camera(([0.0; 3], [1.0; 3]), std::slice::from_ref(&g), &opts);
        // The slab's centre lies over the background: tinted blue, not opaque.
        let (u, vv, _) = cam.project([0.5, 0.5, 1.3]).unwrap();
        let p = pixel(&rgb, w, (u, vv));
        assert!(p[2] > p[0] + 10 && p[0] > 150, "translucent blue over white: {p:?}");
        // Its corners are framed.
        for corner in hand.corners(&hand.boxes[0]) {
            let (u, vv, _) = cam.project(corner).unwrap();
            assert!(u > 0.0 && vv > 0.0 && u < 640.0 && vv < 480.0, "{corner:?} at {u} {vv}");
        }
        // Non-finite hands are skipped, not drawn or framed.
        let bad = HandMark { origin: [f64::NAN; 3], ..hand };
        let o = PictureOptions { hands: vec![bad], ..base };
        assert_eq!(render_picture(&v, &f, std::slice::from_ref(&g), &o).unwrap(), plain);
    }

    #[test]
    fn ranks_run_green_to_red() {
        assert_eq!(ramp(0.0), Rgb(20, 170, 60));
        assert_eq!(ramp(1.0), Rgb(215, 35, 30));
        assert!(ramp(0.5).0 > 200);
    }
}

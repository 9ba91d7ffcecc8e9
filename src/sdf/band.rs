//! Unsigned distance for every cell: exact in a narrow band, propagated closest points beyond.
//!
//! Everything here works in voxel coordinates (`(p - origin) / h`), so cell `(i, j, k)` sits at
//! the point `(i, j, k)`.
//!
//! 1. **Band rasterisation.** Each triangle visits the cells of its bounding box grown by
//!    [`BAND`] voxels, restricted row by row to the slab of its plane `|n . (p - a)| <= BAND`, and
//!    offers its squared distance to each. A cell whose true distance is at most `BAND` lies in
//!    that region of its nearest triangle, so after all triangles it holds the exact nearest
//!    triangle. The inner loop runs along `k` (contiguous memory) in `f32` with the row's
//!    constants hoisted, so it vectorises. Work is split into `x` slabs, each owned by one task
//!    that visits its triangles in face order, so ties and results do not depend on threads.
//!    The winner of each cell is then re-evaluated in `f64` (closest point and distance).
//! 2. **Propagation.** Closest surface points spread outward in eight octant sweeps
//!    ([`propagate`]): each cell keeps the nearest of its own and its three upwind neighbours'
//!    points. A propagated value is the distance to a true surface point, so it never
//!    underestimates; it overestimates where a cell's own nearest point does not reach it,
//!    which is worst inside strongly curved concave regions (about 0.25 voxel at the centre
//!    side of a sphere's band, against a contract of half a voxel).

use rayon::prelude::*;

use super::simd::Fv;
use super::triangle;

/// Half-width of the exactly computed band, in voxels. The contract is "exact within 3 voxels";
/// the extra quarter keeps cells at 3 voxels safely inside after rounding.
pub(crate) const BAND: f64 = 3.25;

const NONE: u32 = u32::MAX;
/// Padding after each slab buffer: the widest kernel block.
const PAD: usize = 8;

/// Squared distance and closest surface point for every cell, structure-of-arrays.
pub(crate) struct Field {
    pub d2: Vec<f32>,
    pub qx: Vec<f32>,
    pub qy: Vec<f32>,
    pub qz: Vec<f32>,
}

/// Per-triangle constants of the vectorised distance loop, relative to corner `a`.
#[derive(Clone, Copy, Default)]
struct RasterTri {
    a: [f32; 3],
    ab: [f32; 3],
    bc: [f32; 3],
    ca: [f32; 3],
    inv_ab2: f32,
    inv_bc2: f32,
    inv_ca2: f32,
    /// Unit normal (zero for a degenerate triangle, which then has no face region).
    n: [f32; 3],
    /// Inward edge normals `n x edge`: `(p - a) . m0 > 0` etc. inside the face region.
    m0: [f32; 3],
    m1: [f32; 3],
    m2: [f32; 3],
    lo: [f64; 3],
    hi: [f64; 3],
    /// Centroid and the radius of the ball around it holding every cell within the band:
    /// the farthest corner's distance plus [`BAND`].
    centre: [f64; 3],
    reach: f64,
    n64: [f64; 3],
    /// `n64 . a`.
    pd: f64,
    flat: bool,
}

fn f32x3(v: [f64; 3]) -> [f32; 3] {
    [v[0] as f32, v[1] as f32, v[2] as f32]
}

fn raster_tri(t: &[[f64; 3]; 3]) -> RasterTri {
    let [a, b, c] = *t;
    let ab = triangle::sub(b, a);
    let bc = triangle::sub(c, b);
    let ca = triangle::sub(a, c);
    let n = triangle::cross(ab, triangle::sub(c, a));
    let nl = triangle::norm(n);
    let mut lo = a;
    let mut hi = a;
    for v in [b, c] {
        for k in 0..3 {
            lo[k] = lo[k].min(v[k]);
            hi[k] = hi[k].max(v[k]);
        }
    }
    let inv = |e: [f64; 3]| {
        let l = triangle::dot(e, e);
        if l > 0.0 { (1.0 / l) as f32 } else { 0.0 }
    };
    // A triangle whose area is tiny against its edges has no reliable normal: treat it as its
    // three edges only.
    let scale = triangle::dot(ab, ab).max(triangle::dot(bc, bc)).max(triangle::dot(ca, ca));
    let flat = nl > 1e-12 * scale && nl > 0.0;
    let centre = [0, 1, 2].map(|k| (a[k] + b[k] + c[k]) / 3.0);
    let reach =
        [a, b, c].iter().map(|v| triangle::norm(triangle::sub(*v, centre))).fold(0.0, f64::max)
            + BAND;
    let mut rt = RasterTri {
        a: f32x3(a),
        ab: f32x3(ab),
        bc: f32x3(bc),
        ca: f32x3(ca),
        inv_ab2: inv(ab),
        inv_bc2: inv(bc),
        inv_ca2: inv(ca),
        lo,
        hi,
        centre,
        reach,
        flat,
        ..Default::default()
    };
    if flat {
        let n64 = [n[0] / nl, n[1] / nl, n[2] / nl];
        rt.n64 = n64;
        rt.pd = triangle::dot(n64, a);
        rt.n = f32x3(n64);
        rt.m0 = f32x3(triangle::cross(n64, ab));
        rt.m1 = f32x3(triangle::cross(n64, bc));
        rt.m2 = f32x3(triangle::cross(n64, ca));
    }
    rt
}

/// The integer cells `k` with `lo <= k <= hi` and `0 <= k <= top`, if any. Truncating casts
/// instead of `ceil`/`floor`, which are library calls on baseline x86-64.
#[inline]
pub(crate) fn cell_range(lo: f64, hi: f64, top: usize) -> Option<(usize, usize)> {
    let lo = lo.max(0.0);
    let hi = hi.min(top as f64);
    if !(lo <= hi) {
        return None;
    }
    // i64 conversions are single instructions; u64 ones are not.
    let t = lo as i64;
    let k0 = if (t as f64) < lo { t + 1 } else { t };
    let k1 = hi as i64;
    (k0 <= k1).then_some((k0 as usize, k1 as usize))
}

/// Triangles per `x` slab (CSR), each list in ascending face order. A triangle is listed for
/// every slab its box grown by `grow` voxels touches.
pub(crate) struct SlabBins {
    pub offsets: Vec<usize>,
    pub items: Vec<u32>,
}

pub(crate) fn bin_by_slab(tris: &[[[f64; 3]; 3]], dim: usize, grow: f64) -> SlabBins {
    let range = |t: &[[f64; 3]; 3]| {
        let lo = t[0][0].min(t[1][0]).min(t[2][0]) - grow;
        let hi = t[0][0].max(t[1][0]).max(t[2][0]) + grow;
        cell_range(lo, hi, dim - 1)
    };
    let mut counts = vec![0usize; dim + 1];
    for t in tris {
        if let Some((i0, i1)) = range(t) {
            for c in &mut counts[i0..=i1] {
                *c += 1;
            }
        }
    }
    let mut offsets = vec![0usize; dim + 1];
    for i in 0..dim {
        offsets[i + 1] = offsets[i] + counts[i];
    }
    let mut fill = offsets.clone();
    let mut items = vec![0u32; offsets[dim]];
    for (f, t) in tris.iter().enumerate() {
        if let Some((i0, i1)) = range(t) {
            for i in i0..=i1 {
                items[fill[i]] = f as u32;
                fill[i] += 1;
            }
        }
    }
    SlabBins { offsets, items }
}

/// Exact distances in the band plus candidates around it; every other cell gets `d2 = inf`.
pub(crate) fn rasterize(tris: &[[[f64; 3]; 3]], dim: usize) -> Field {
    let n = dim * dim * dim;
    let plane = dim * dim;
    // Each slab derives the raster form of its triangles as it goes rather than all of them
    // being kept (216 bytes per triangle, 2 GB for a 10-million-face mesh); a triangle is met
    // by about seven slabs, and deriving it is cheap beside rasterizing it.
    let bins = bin_by_slab(tris, dim, BAND);
    let mut field = Field {
        d2: vec![f32::INFINITY; n],
        qx: vec![f32::NAN; n],
        qy: vec![f32::NAN; n],
        qz: vec![f32::NAN; n],
    };
    field
        .d2
        .par_chunks_mut(plane)
        .zip(field.qx.par_chunks_mut(plane))
        .zip(field.qy.par_chunks_mut(plane))
        .zip(field.qz.par_chunks_mut(plane))
        .enumerate()
        .for_each(|(i, (((d2, qx), qy), qz))| {
            // Local copies padded by PAD, so a kernel block may run past a row's end (its
            // extra lanes are masked to +inf and change nothing).
            let mut best = vec![f32::INFINITY; plane + PAD];
            let mut ids = vec![NONE; plane + PAD];
            let list = &bins.items[bins.offsets[i]..bins.offsets[i + 1]];
            raster_list(tris, list, i, dim, &mut best, &mut ids);
            // Re-evaluate each winner in f64.
            let x = i as f64;
            for (c, &f) in ids[..plane].iter().enumerate() {
                if f == NONE {
                    continue;
                }
                let p = [x, (c / dim) as f64, (c % dim) as f64];
                let t = &tris[f as usize];
                let q = triangle::closest_point(p, t[0], t[1], t[2]);
                let d = triangle::sub(p, q);
                d2[c] = triangle::dot(d, d) as f32;
                qx[c] = q[0] as f32;
                qy[c] = q[1] as f32;
                qz[c] = q[2] as f32;
            }
        });
    field
}

/// Offers every listed triangle to slab `i`, with 8-lane blocks where the CPU has AVX2 and
/// 4-lane (SSE) blocks otherwise; both give identical bits.
fn raster_list(
    tris: &[[[f64; 3]; 3]],
    list: &[u32],
    i: usize,
    dim: usize,
    d2: &mut [f32],
    ids: &mut [u32],
) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            unsafe { raster_list_avx2(tris, list, i, dim, d2, ids) };
            return;
        }
    }
    for &f in list {
        raster_slab::<4>(&raster_tri(&tris[f as usize]), f, i, dim, d2, ids);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn raster_list_avx2(
    tris: &[[[f64; 3]; 3]],
    list: &[u32],
    i: usize,
    dim: usize,
    d2: &mut [f32],
    ids: &mut [u32],
) {
    for &f in list {
        raster_slab::<8>(&raster_tri(&tris[f as usize]), f, i, dim, d2, ids);
    }
}

/// Offers triangle `t` (face `f`) to the cells of slab `i` in its band region. `d2` and `ids`
/// are the slab's `dim * dim` cells plus `PAD` of padding.
#[inline(always)]
fn raster_slab<const N: usize>(
    t: &RasterTri,
    f: u32,
    i: usize,
    dim: usize,
    d2: &mut [f32],
    ids: &mut [u32],
) {
    let r = BAND;
    let x = i as f64;
    let (mut y0, mut y1) = (t.lo[1] - r, t.hi[1] + r);
    let (z0b, z1b) = (t.lo[2] - r, t.hi[2] + r);
    let n = t.n64;
    // Per row, the plane slab |n . p - pd| <= r bounds z to zc(y) -/+ half, zc affine in y.
    let mut zrow: Option<(f64, f64, f64)> = None;
    if t.flat {
        // Skip the slab when the plane stays farther than the band over the whole (y, z) box.
        let base = n[0] * x - t.pd;
        let (ya, yb) = (n[1] * y0, n[1] * y1);
        let (za, zb) = (n[2] * z0b, n[2] * z1b);
        let lo = base + min(ya, yb) + min(za, zb);
        let hi = base + max(ya, yb) + max(za, zb);
        if lo > r || hi < -r {
            return;
        }
        if n[1].abs() > 1e-6 {
            let b = t.pd - n[0] * x;
            let inv = 1.0 / n[1];
            let ya = (b - n[2] * z0b) * inv;
            let yb = (b - n[2] * z1b) * inv;
            let half = r * inv.abs();
            y0 = max(y0, min(ya, yb) - half);
            y1 = min(y1, max(ya, yb) + half);
        }
        if n[2].abs() > 1e-6 {
            let inv = 1.0 / n[2];
            zrow = Some(((t.pd - n[0] * x) * inv, -n[1] * inv, r * inv.abs()));
        }
    }
    // The ball around the centroid bounds the band region too: it is the tighter bound for
    // small triangles, the plane slab for large ones.
    let dx = x - t.centre[0];
    let rem = t.reach * t.reach - dx * dx;
    if rem < 0.0 {
        return;
    }
    let hy = rem.sqrt();
    y0 = max(y0, t.centre[1] - hy);
    y1 = min(y1, t.centre[1] + hy);
    let Some((j0, j1)) = cell_range(y0, y1, dim - 1) else {
        return;
    };
    let px = (x - t.a[0] as f64) as f32;
    for j in j0..=j1 {
        let y = j as f64;
        let (mut z0, mut z1) = (z0b, z1b);
        if let Some((c0, c1, half)) = zrow {
            let zc = c0 + c1 * y;
            z0 = max(z0, zc - half);
            z1 = min(z1, zc + half);
        }
        let dy = y - t.centre[1];
        let rem_z = rem - dy * dy;
        if rem_z < 0.0 {
            continue;
        }
        let hz = rem_z.sqrt();
        z0 = max(z0, t.centre[2] - hz);
        z1 = min(z1, t.centre[2] + hz);
        let Some((k0, k1)) = cell_range(z0, z1, dim - 1) else {
            continue;
        };
        let py = (y - t.a[1] as f64) as f32;
        let row = j * dim;
        let len = k1 - k0 + 1;
        raster_row::<N>(t, f, px, py, k0, len, &mut d2[row + k0..], &mut ids[row + k0..]);
    }
}

#[inline(always)]
fn min(a: f64, b: f64) -> f64 {
    if a < b { a } else { b }
}
#[inline(always)]
fn max(a: f64, b: f64) -> f64 {
    if a > b { a } else { b }
}

/// The vectorised kernel: squared distance from `(px, py, k - a.z)` (relative to corner `a`)
/// for `len` consecutive `k` from `k0`, kept where it beats the cell's current best. `d2` and
/// `ids` start at cell `k0` and extend at least `N - 1` cells past the last one.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn raster_row<const N: usize>(
    t: &RasterTri,
    f: u32,
    px: f32,
    py: f32,
    k0: usize,
    len: usize,
    d2: &mut [f32],
    ids: &mut [u32],
) {
    let [ab, bc, ca] = [t.ab, t.bc, t.ca];
    let (n, m0, m1, m2) = (t.n, t.m0, t.m1, t.m2);
    // Row constants: every quantity below is affine in pz.
    let dn_r = px * n[0] + py * n[1];
    let s0_r = px * m0[0] + py * m0[1];
    let (ubx, uby) = (px - ab[0], py - ab[1]); // p - b
    let (ucx, ucy) = (px + ca[0], py + ca[1]); // p - c
    let s1_r = ubx * m1[0] + uby * m1[1];
    let s2_r = ucx * m2[0] + ucy * m2[1];
    let t0_r = px * ab[0] + py * ab[1];
    let t1_r = ubx * bc[0] + uby * bc[1];
    let t2_r = ucx * ca[0] + ucy * ca[1];
    let z0 = k0 as f32 - t.a[2];
    let sp = Fv::<N>::splat;
    let (zero, one) = (sp(0.0), sp(1.0));
    let (n2, m02, m12, m22) = (sp(n[2]), sp(m0[2]), sp(m1[2]), sp(m2[2]));
    let (ab0, ab1, ab2) = (sp(ab[0]), sp(ab[1]), sp(ab[2]));
    let (bc0, bc1, bc2) = (sp(bc[0]), sp(bc[1]), sp(bc[2]));
    let (ca0, ca1, ca2) = (sp(ca[0]), sp(ca[1]), sp(ca[2]));
    let (iab, ibc, ica) = (sp(t.inv_ab2), sp(t.inv_bc2), sp(t.inv_ca2));
    let (pxv, pyv, ubxv, ubyv, ucxv, ucyv) = (sp(px), sp(py), sp(ubx), sp(uby), sp(ucx), sp(ucy));
    let lane = Fv::<N>::lanes();
    let idv = [f; N];
    // Blocks of N cells, each a handful of SSE instructions per quantity; a block may run
    // past the row into the padding, its extra lanes masked off.
    let mut base = 0;
    while base < len {
        let d2b: &mut [f32; N] = (&mut d2[base..base + N]).try_into().unwrap();
        let idb: &mut [u32; N] = (&mut ids[base..base + N]).try_into().unwrap();
        let pz = sp(z0 + base as f32) + lane;
        let dn = sp(dn_r) + pz * n2;
        let s0 = sp(s0_r) + pz * m02;
        let ubz = pz - ab2;
        let ucz = pz + ca2;
        let s1 = sp(s1_r) + ubz * m12;
        let s2 = sp(s2_r) + ucz * m22;
        let t0 = ((sp(t0_r) + pz * ab2) * iab).max(zero).min(one);
        let t1 = ((sp(t1_r) + ubz * bc2) * ibc).max(zero).min(one);
        let t2 = ((sp(t2_r) + ucz * ca2) * ica).max(zero).min(one);
        let (r0x, r0y, r0z) = (pxv - t0 * ab0, pyv - t0 * ab1, pz - t0 * ab2);
        let (r1x, r1y, r1z) = (ubxv - t1 * bc0, ubyv - t1 * bc1, ubz - t1 * bc2);
        let (r2x, r2y, r2z) = (ucxv - t2 * ca0, ucyv - t2 * ca1, ucz - t2 * ca2);
        let e0 = r0x * r0x + r0y * r0y + r0z * r0z;
        let e1 = r1x * r1x + r1y * r1y + r1z * r1z;
        let e2 = r2x * r2x + r2y * r2y + r2z * r2z;
        let inside = s0.gt(zero).and(s1.gt(zero)).and(s2.gt(zero));
        let dd = Fv::select(inside, dn * dn, e0.min(e1).min(e2));
        let valid = lane.lt(sp((len - base) as f32));
        let cur = Fv(*d2b);
        let better = dd.lt(cur).and(valid);
        *d2b = Fv::select(better, dd, cur).0;
        *idb = better.select_u32(idv, *idb);
        base += N;
    }
}

#[inline(always)]
fn relax(
    d2: &mut f32,
    q: (&mut f32, &mut f32, &mut f32),
    from: (f32, f32, f32),
    p: (f32, f32, f32),
) {
    let dx = p.0 - from.0;
    let dy = p.1 - from.1;
    let dz = p.2 - from.2;
    let c = dx * dx + dy * dy + dz * dz;
    // NaN (no candidate yet) compares false and keeps the current value.
    let better = c < *d2;
    *d2 = if better { c } else { *d2 };
    *q.0 = if better { from.0 } else { *q.0 };
    *q.1 = if better { from.1 } else { *q.1 };
    *q.2 = if better { from.2 } else { *q.2 };
}

/// Relaxes row `dst` (the cells at `(x, y, k)`) from row `src` of the same layout.
#[inline(always)]
fn relax_rows(
    dst: (&mut [f32], &mut [f32], &mut [f32], &mut [f32]),
    src: (&[f32], &[f32], &[f32]),
    x: f32,
    y: f32,
) {
    let (d2, qx, qy, qz) = dst;
    let (sx, sy, sz) = src;
    let n = d2.len();
    let (qx, qy, qz, sx, sy, sz) =
        (&mut qx[..n], &mut qy[..n], &mut qz[..n], &sx[..n], &sy[..n], &sz[..n]);
    for k in 0..n {
        relax(
            &mut d2[k],
            (&mut qx[k], &mut qy[k], &mut qz[k]),
            (sx[k], sy[k], sz[k]),
            (x, y, k as f32),
        );
    }
}

/// Raw pointers to the four field arrays, shared by the wavefront tasks of one sweep.
#[derive(Clone, Copy)]
struct FieldPtr {
    d2: *mut f32,
    qx: *mut f32,
    qy: *mut f32,
    qz: *mut f32,
}
// SAFETY: tasks only touch disjoint rows through it (see `sweep`).
unsafe impl Send for FieldPtr {}
// SAFETY: as for `Send`: concurrent tasks write disjoint rows and read nothing another writes.
unsafe impl Sync for FieldPtr {}

/// Eight octant sweeps (Danielsson's vector propagation): for each sign pattern `(di, dj, dk)`
/// the cells are visited in that order and each takes the closest point of its three upwind
/// face neighbours when it is nearer. A closest point can so travel along any monotone
/// staircase, close to the straight path from the surface, in one of the eight sweeps.
///
/// Parallel without changing a bit: the `j` range is cut into one block per thread, each
/// block a long-running task that walks the planes in sweep order. A row needs the same row of
/// the previous plane (same block, done before) and the previous row of its plane (same block,
/// or the last row of block `b - 1`), so block `b` starts plane `si` once block `b - 1` has
/// finished it, and every row sees exactly what the sequential sweep would show it. A waiting
/// block lends its thread to other rayon work (`yield_now`), so fewer free threads than blocks
/// only slows it down.
pub(crate) fn propagate(field: &mut Field, dim: usize) {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let ptr = FieldPtr {
        d2: field.d2.as_mut_ptr(),
        qx: field.qx.as_mut_ptr(),
        qy: field.qy.as_mut_ptr(),
        qz: field.qz.as_mut_ptr(),
    };
    let blocks = rayon::current_num_threads().clamp(1, dim / 8 + 1);
    let bounds: Vec<usize> = (0..=blocks).map(|b| b * dim / blocks).collect();
    for oct in 0..8 {
        let (fi, fj, fk) = (oct & 4 == 0, oct & 2 == 0, oct & 1 == 0);
        let along = |s: usize, fwd: bool| if fwd { s } else { dim - 1 - s };
        let done: Vec<AtomicUsize> = (0..blocks).map(|_| AtomicUsize::new(0)).collect();
        let run = |b: usize| {
            for si in 0..dim {
                if b > 0 {
                    while done[b - 1].load(Ordering::Acquire) <= si {
                        if rayon::yield_now() != Some(rayon::Yield::Executed) {
                            std::hint::spin_loop();
                        }
                    }
                }
                let i = along(si, fi);
                let up_i = (si > 0).then(|| along(si - 1, fi));
                for sj in bounds[b]..bounds[b + 1] {
                    let j = along(sj, fj);
                    let up_j = (sj > 0).then(|| along(sj - 1, fj));
                    // SAFETY: row (i, j) is this block's alone; the rows it reads are finished
                    // (earlier in this loop, or published by `done[b - 1]`) and not written again
                    // during this sweep.
                    unsafe { sweep_row(ptr, dim, i, j, up_i, up_j, fk) };
                }
                done[b].store(si + 1, Ordering::Release);
            }
        };
        if blocks == 1 {
            run(0);
        } else {
            let run = &run;
            rayon::scope(|s| {
                for b in (1..blocks).rev() {
                    s.spawn(move |_| run(b));
                }
                run(0);
            });
        }
    }
}

/// One row of a sweep: relax from the upwind rows in `i` and `j` (vectorised), then along `k`.
///
/// # Safety
/// No other thread may access row `(i, j)` or write rows `(up_i, j)`, `(i, up_j)` meanwhile.
unsafe fn sweep_row(
    p: FieldPtr,
    dim: usize,
    i: usize,
    j: usize,
    up_i: Option<usize>,
    up_j: Option<usize>,
    fk: bool,
) {
    let row = |i: usize, j: usize| (i * dim + j) * dim;
    let t = row(i, j);
    // SAFETY: in bounds (i, j < dim), and exclusive per the caller's contract.
    let (d2, qx, qy, qz) = unsafe {
        (
            std::slice::from_raw_parts_mut(p.d2.add(t), dim),
            std::slice::from_raw_parts_mut(p.qx.add(t), dim),
            std::slice::from_raw_parts_mut(p.qy.add(t), dim),
            std::slice::from_raw_parts_mut(p.qz.add(t), dim),
        )
    };
    let (x, y) = (i as f32, j as f32);
    for s in [up_i.map(|u| row(u, j)), up_j.map(|u| row(i, u))].into_iter().flatten() {
        // SAFETY: a different row from `t`, not written while this runs.
        let (sx, sy, sz) = unsafe {
            (
                std::slice::from_raw_parts(p.qx.add(s), dim),
                std::slice::from_raw_parts(p.qy.add(s), dim),
                std::slice::from_raw_parts(p.qz.add(s), dim),
            )
        };
        relax_rows((&mut *d2, &mut *qx, &mut *qy, &mut *qz), (sx, sy, sz), x, y);
    }
    // Along k the candidate of the previous cell is carried in registers; updates are rare
    // after the first sweeps, so the branch predicts well and the chain stays short.
    if fk {
        let mut c = (qx[0], qy[0], qz[0]);
        for k in 1..dim {
            chain_step(k, &mut c, x, y, d2, qx, qy, qz);
        }
    } else {
        let mut c = (qx[dim - 1], qy[dim - 1], qz[dim - 1]);
        for k in (0..dim - 1).rev() {
            chain_step(k, &mut c, x, y, d2, qx, qy, qz);
        }
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn chain_step(
    k: usize,
    c: &mut (f32, f32, f32),
    x: f32,
    y: f32,
    d2: &mut [f32],
    qx: &mut [f32],
    qy: &mut [f32],
    qz: &mut [f32],
) {
    let (dx, dy, dz) = (x - c.0, y - c.1, k as f32 - c.2);
    let cand = dx * dx + dy * dy + dz * dz;
    if cand < d2[k] {
        d2[k] = cand;
        qx[k] = c.0;
        qy[k] = c.1;
        qz[k] = c.2;
    } else {
        *c = (qx[k], qy[k], qz[k]);
    }
}

//! Inside or outside for every cell: the generalized winding number `w` (inside iff `w > 0.5`),
//! evaluated exactly only where it is not already known.
//!
//! Work in voxel coordinates. Write `w = c + r`, where `c` counts signed crossings of the mesh
//! along the vertical line below the cell (`+1` entering through a face whose normal points
//! down, `-1` leaving through one pointing up), and `r` is the rest:
//!
//! - `c` is cheap for every cell at once: each triangle is scan-converted onto the `(x, y)`
//!   columns it covers, with exact integer orientation tests on fixed-point coordinates and
//!   symbolic perturbation for columns through edges and vertices, so neighbouring triangles
//!   always agree and a closed mesh is never double counted or missed.
//! - `r` jumps only on the vertical "curtains" above boundary edges (edges whose two sides do not
//!   cancel: holes, flipped or duplicated faces), and is smooth elsewhere; for a closed mesh it
//!   is 0. Counting from the top instead (`c - total`) moves the curtains below the edges, so a
//!   block above a hole is clean one way.
//!
//! The grid is cut into 8^3 blocks. The exact (fast, Barill et al.) winding number is evaluated
//! at the block corners; a block that no curtain crosses (in one of the two directions), whose
//! corner values of `r` agree within [`TAU`], takes `r` by trilinear interpolation. Cells whose
//! estimate lands within [`DELTA`] of 0.5 are evaluated exactly. Other blocks are split in
//! eight, recursively, down to 2-voxel blocks, whose cells are all evaluated exactly.

use std::collections::HashMap;

use rayon::prelude::*;

use super::band::{Field, SlabBins};
use super::bvh::Bvh;

/// Top-level block edge, in voxels.
const BLOCK: usize = 8;
/// Largest spread of `r` over a block's corners that still allows interpolation.
const TAU: f64 = 0.1;
/// Estimates closer than this to the 0.5 threshold are evaluated exactly.
const DELTA: f64 = 0.25;
/// Fixed-point scale of the orientation tests: 2^30 units per voxel.
const FIX: f64 = (1u64 << 30) as f64;
const FIX_I: i64 = 1 << 30;
/// Slack of the curtain-box test, in voxels.
const MARGIN: f64 = 1e-6;

/// Signed crossings of the `(i, j)` columns of one `x` slab, sorted by `j` then height.
pub(crate) struct SlabCrossings {
    offsets: Vec<u32>,
    z: Vec<f64>,
    s: Vec<i8>,
}

impl SlabCrossings {
    #[inline]
    fn column(&self, j: usize) -> (&[f64], &[i8]) {
        let (a, b) = (self.offsets[j] as usize, self.offsets[j + 1] as usize);
        (&self.z[a..b], &self.s[a..b])
    }
}

/// `orient2d(u, v, p)` for the canonical order of the edge, with symbolic perturbation of `p`
/// by `(eps, eps^2)` when it is exactly 0. Returns the sign (0 only for a zero-length edge)
/// and the unperturbed value. The same edge seen from both of its triangles gives the same
/// answer because the evaluation order depends only on the two endpoints.
#[inline]
fn orient(u: [i64; 2], v: [i64; 2], p: [i64; 2]) -> (i32, f64) {
    let (a, b, flip) = if (u[0], u[1]) <= (v[0], v[1]) { (u, v, 1) } else { (v, u, -1) };
    let e = (b[0] - a[0]) as i128 * (p[1] - a[1]) as i128
        - (b[1] - a[1]) as i128 * (p[0] - a[0]) as i128;
    let s = if e != 0 {
        e.signum() as i32
    } else if b[1] != a[1] {
        -((b[1] - a[1]).signum() as i32)
    } else {
        (b[0] - a[0]).signum() as i32
    };
    (s * flip, (e as f64) * flip as f64)
}

#[inline]
fn fix(v: f64) -> i64 {
    (v * FIX).round() as i64
}

/// Scan-converts every triangle onto the columns.
pub(crate) fn crossings(tris: &[[[f64; 3]; 3]], dim: usize, bins: &SlabBins) -> Vec<SlabCrossings> {
    let fixed: Vec<[[i64; 2]; 3]> =
        tris.iter().map(|t| [0, 1, 2].map(|c| [fix(t[c][0]), fix(t[c][1])])).collect();
    (0..dim)
        .into_par_iter()
        .map(|i| {
            let px = i as i64 * FIX_I;
            let mut hits: Vec<(u32, f64, i8)> = Vec::new();
            for &f in &bins.items[bins.offsets[i]..bins.offsets[i + 1]] {
                let [a, b, c] = fixed[f as usize];
                let xmin = a[0].min(b[0]).min(c[0]);
                let xmax = a[0].max(b[0]).max(c[0]);
                if px < xmin || px > xmax {
                    continue;
                }
                let ymin = a[1].min(b[1]).min(c[1]);
                let ymax = a[1].max(b[1]).max(c[1]);
                let j0 = ymin.div_euclid(FIX_I) + i64::from(ymin.rem_euclid(FIX_I) != 0);
                let j1 = ymax.div_euclid(FIX_I);
                let (j0, j1) = (j0.max(0), j1.min(dim as i64 - 1));
                let t = &tris[f as usize];
                for j in j0..=j1 {
                    let p = [px, j * FIX_I];
                    let (sab, eab) = orient(a, b, p);
                    let (sbc, ebc) = orient(b, c, p);
                    let (sca, eca) = orient(c, a, p);
                    let s = if sab > 0 && sbc > 0 && sca > 0 {
                        -1i8 // counter-clockwise from above: normal up, leaving
                    } else if sab < 0 && sbc < 0 && sca < 0 {
                        1i8
                    } else {
                        continue;
                    };
                    let sum = eab + ebc + eca;
                    let z = if sum != 0.0 {
                        (ebc * t[0][2] + eca * t[1][2] + eab * t[2][2]) / sum
                    } else {
                        (t[0][2] + t[1][2] + t[2][2]) / 3.0
                    };
                    hits.push((j as u32, z, s));
                }
            }
            hits.sort_by(|p, q| p.0.cmp(&q.0).then(p.1.total_cmp(&q.1)).then(p.2.cmp(&q.2)));
            let mut offsets = vec![0u32; dim + 1];
            for h in &hits {
                offsets[h.0 as usize + 1] += 1;
            }
            for j in 0..dim {
                offsets[j + 1] += offsets[j];
            }
            SlabCrossings {
                offsets,
                z: hits.iter().map(|h| h.1).collect(),
                s: hits.iter().map(|h| h.2).collect(),
            }
        })
        .collect()
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// `c` counted from below.
    Up,
    /// `c` counted from above: `c_up - total`.
    Down,
}

struct Ctx<'a> {
    dim: usize,
    h: f64,
    cross: &'a [SlabCrossings],
    bvh: &'a Bvh,
    edges: &'a [[[f64; 3]; 2]],
    field: &'a Field,
}

impl Ctx<'_> {
    /// Crossings below height `k` in column `(i, j)`, and the column total.
    #[inline]
    fn count(&self, i: usize, j: usize, k: usize) -> (i32, i32) {
        let (z, s) = self.cross[i].column(j);
        let kf = k as f64;
        let mut below = 0i32;
        let mut total = 0i32;
        for (zz, ss) in z.iter().zip(s) {
            total += *ss as i32;
            if *zz < kf {
                below += *ss as i32;
            }
        }
        (below, total)
    }

    #[inline]
    fn c_mode(&self, mode: Mode, i: usize, j: usize, k: usize) -> i32 {
        let (below, total) = self.count(i, j, k);
        match mode {
            Mode::Up => below,
            Mode::Down => below - total,
        }
    }

    #[inline]
    fn exact(&self, i: usize, j: usize, k: usize) -> f64 {
        self.bvh.winding_number([i as f64, j as f64, k as f64])
    }

    /// Does the curtain above (`.0`) or below (`.1`) boundary edge `e` meet the box?
    fn curtain_hits(&self, e: usize, lo: [usize; 3], hi: [usize; 3]) -> (bool, bool) {
        let [u, v] = self.edges[e];
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        for a in 0..2 {
            let d = v[a] - u[a];
            let (l, hh) = (lo[a] as f64 - MARGIN, hi[a] as f64 + MARGIN);
            if d == 0.0 {
                if u[a] < l || u[a] > hh {
                    return (false, false);
                }
            } else {
                let (mut ta, mut tb) = ((l - u[a]) / d, (hh - u[a]) / d);
                if ta > tb {
                    std::mem::swap(&mut ta, &mut tb);
                }
                t0 = t0.max(ta);
                t1 = t1.min(tb);
                if t0 > t1 {
                    return (false, false);
                }
            }
        }
        let za = u[2] + t0 * (v[2] - u[2]);
        let zb = u[2] + t1 * (v[2] - u[2]);
        (za.min(zb) <= hi[2] as f64 + MARGIN, za.max(zb) >= lo[2] as f64 - MARGIN)
    }

    /// The cells a block owns along one axis: `[lo, hi)`, or `[lo, hi]` on the last plane.
    #[inline]
    fn owned(&self, lo: usize, hi: usize) -> std::ops::Range<usize> {
        if hi == self.dim - 1 { lo..hi + 1 } else { lo..hi }
    }

    #[inline]
    fn write(&self, out: &mut [f32], i_base: usize, i: usize, j: usize, k: usize, inside: bool) {
        let dim = self.dim;
        let c = (i * dim + j) * dim + k;
        let d = (self.field.d2[c].max(0.0) as f64).sqrt() * self.h;
        let v = if inside { -d } else { d };
        out[((i - i_base) * dim + j) * dim + k] = v as f32 + 0.0;
    }

    fn memo_exact(&self, memo: &mut HashMap<u64, f64>, i: usize, j: usize, k: usize) -> f64 {
        let key = ((i as u64) << 42) | ((j as u64) << 21) | k as u64;
        *memo.entry(key).or_insert_with(|| self.exact(i, j, k))
    }

    #[allow(clippy::too_many_arguments)]
    fn solve(
        &self,
        lo: [usize; 3],
        hi: [usize; 3],
        w: [f64; 8],
        edges: &[u32],
        memo: &mut HashMap<u64, f64>,
        out: &mut [f32],
        i_base: usize,
    ) {
        let mut mine = Vec::new();
        let (mut up_dirty, mut down_dirty) = (false, false);
        for &e in edges {
            let (u, d) = self.curtain_hits(e as usize, lo, hi);
            if u || d {
                mine.push(e);
            }
            up_dirty |= u;
            down_dirty |= d;
        }
        let corner = |c: usize| -> [usize; 3] {
            [
                if c & 4 != 0 { hi[0] } else { lo[0] },
                if c & 2 != 0 { hi[1] } else { lo[1] },
                if c & 1 != 0 { hi[2] } else { lo[2] },
            ]
        };
        for mode in [Mode::Up, Mode::Down] {
            if (mode == Mode::Up && up_dirty) || (mode == Mode::Down && down_dirty) {
                continue;
            }
            let mut r = [0.0; 8];
            for (c, rc) in r.iter_mut().enumerate() {
                let [i, j, k] = corner(c);
                *rc = w[c] - self.c_mode(mode, i, j, k) as f64;
            }
            let rmin = r.iter().cloned().fold(f64::INFINITY, f64::min);
            let rmax = r.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            if rmax - rmin <= TAU {
                self.fill(lo, hi, &r, mode, memo, out, i_base);
                return;
            }
        }
        if (0..3).all(|a| hi[a] - lo[a] <= 2) {
            for i in self.owned(lo[0], hi[0]) {
                for j in self.owned(lo[1], hi[1]) {
                    for k in self.owned(lo[2], hi[2]) {
                        let wv = self.memo_exact(memo, i, j, k);
                        self.write(out, i_base, i, j, k, wv > 0.5);
                    }
                }
            }
            return;
        }
        // Split every axis longer than 2 at its midpoint.
        let cuts: [Vec<usize>; 3] = [0, 1, 2].map(|a| {
            if hi[a] - lo[a] >= 2 {
                vec![lo[a], (lo[a] + hi[a]) / 2, hi[a]]
            } else {
                vec![lo[a], hi[a]]
            }
        });
        for xi in 0..cuts[0].len() - 1 {
            for yi in 0..cuts[1].len() - 1 {
                for zi in 0..cuts[2].len() - 1 {
                    let clo = [cuts[0][xi], cuts[1][yi], cuts[2][zi]];
                    let chi = [cuts[0][xi + 1], cuts[1][yi + 1], cuts[2][zi + 1]];
                    let mut cw = [0.0; 8];
                    for (c, wc) in cw.iter_mut().enumerate() {
                        let p = [
                            if c & 4 != 0 { chi[0] } else { clo[0] },
                            if c & 2 != 0 { chi[1] } else { clo[1] },
                            if c & 1 != 0 { chi[2] } else { clo[2] },
                        ];
                        // Reuse the parent's corner where the child's coincides.
                        let parent = (0..8).find(|&pc| corner(pc) == p);
                        *wc = match parent {
                            Some(pc) => w[pc],
                            None => self.memo_exact(memo, p[0], p[1], p[2]),
                        };
                    }
                    // Ownership follows from the same rule as the parent's: `[lo, hi)`, closed
                    // only on the grid's last plane, so siblings never write the same cell.
                    self.solve(clo, chi, cw, &mine, memo, out, i_base);
                }
            }
        }
    }

    /// Signs of a clean block from `c + trilinear(r)`.
    #[allow(clippy::too_many_arguments)]
    fn fill(
        &self,
        lo: [usize; 3],
        hi: [usize; 3],
        r: &[f64; 8],
        mode: Mode,
        memo: &mut HashMap<u64, f64>,
        out: &mut [f32],
        i_base: usize,
    ) {
        let inv = [0, 1, 2].map(|a| 1.0 / (hi[a] - lo[a]) as f64);
        let kr = self.owned(lo[2], hi[2]);
        for i in self.owned(lo[0], hi[0]) {
            let fx = (i - lo[0]) as f64 * inv[0];
            for j in self.owned(lo[1], hi[1]) {
                let fy = (j - lo[1]) as f64 * inv[1];
                // r along this column: linear in z between the bilinear bottom and top values.
                let bil = |z: usize| {
                    let c = |x: usize, y: usize| r[(x << 2) | (y << 1) | z];
                    (c(0, 0) * (1.0 - fy) + c(0, 1) * fy) * (1.0 - fx)
                        + (c(1, 0) * (1.0 - fy) + c(1, 1) * fy) * fx
                };
                let (r0, r1) = (bil(0), bil(1));
                let (z, s) = self.cross[i].column(j);
                let total: i32 = s.iter().map(|&v| v as i32).sum();
                let mut below = 0i32;
                let mut next = 0usize;
                for k in kr.clone() {
                    let kf = k as f64;
                    while next < z.len() && z[next] < kf {
                        below += s[next] as i32;
                        next += 1;
                    }
                    let c = if mode == Mode::Up { below } else { below - total };
                    let fz = (k - lo[2]) as f64 * inv[2];
                    let est = c as f64 + r0 + (r1 - r0) * fz;
                    let inside = if (est - 0.5).abs() < DELTA {
                        self.memo_exact(memo, i, j, k) > 0.5
                    } else {
                        est > 0.5
                    };
                    self.write(out, i_base, i, j, k, inside);
                }
            }
        }
    }
}

/// The final signed values in metres: the magnitude from `field`, the sign from the winding
/// number.
pub(crate) fn signed_values(
    field: &Field,
    dim: usize,
    h: f64,
    cross: &[SlabCrossings],
    bvh: &Bvh,
    edges: &[[[f64; 3]; 2]],
) -> Vec<f32> {
    let mut lat: Vec<usize> = (0..dim).step_by(BLOCK).collect();
    if *lat.last().unwrap() != dim - 1 {
        lat.push(dim - 1);
    }
    let nl = lat.len();
    let ctx = Ctx { dim, h, cross, bvh, edges, field };
    let corner_w: Vec<f64> = (0..nl * nl * nl)
        .into_par_iter()
        .map(|n| ctx.exact(lat[n / (nl * nl)], lat[(n / nl) % nl], lat[n % nl]))
        .collect();
    let wl = |a: usize, b: usize, c: usize| corner_w[(a * nl + b) * nl + c];
    let all_edges: Vec<u32> = (0..edges.len() as u32).collect();

    let plane = dim * dim;
    let mut values = vec![0.0f32; dim * plane];
    let mut chunks: Vec<(usize, &mut [f32])> = Vec::with_capacity(nl - 1);
    let mut rest: &mut [f32] = &mut values;
    for m in 0..nl - 1 {
        let own = ctx.owned(lat[m], lat[m + 1]);
        let (head, tail) = rest.split_at_mut(own.len() * plane);
        chunks.push((m, head));
        rest = tail;
    }
    chunks.into_par_iter().for_each(|(m, out)| {
        let mut memo = HashMap::new();
        // Edges whose curtains can reach this x block at all.
        let xs: Vec<u32> = all_edges
            .iter()
            .copied()
            .filter(|&e| {
                let (u, d) =
                    ctx.curtain_hits(e as usize, [lat[m], 0, 0], [lat[m + 1], dim - 1, dim - 1]);
                u || d
            })
            .collect();
        for my in 0..nl - 1 {
            for mz in 0..nl - 1 {
                let lo = [lat[m], lat[my], lat[mz]];
                let hi = [lat[m + 1], lat[my + 1], lat[mz + 1]];
                let mut w = [0.0; 8];
                for (c, wc) in w.iter_mut().enumerate() {
                    *wc = wl(m + (c >> 2), my + ((c >> 1) & 1), mz + (c & 1));
                }
                ctx.solve(lo, hi, w, &xs, &mut memo, out, lat[m]);
            }
        }
    });
    values
}

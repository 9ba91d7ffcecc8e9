//! A bounding volume hierarchy over the mesh triangles in flat arrays, with the two queries the
//! builder needs: the fast generalized winding number of Barill et al. 2018 ("Fast winding
//! numbers for soups and clouds"), and the nearest triangle to a point.
//!
//! Layout: `nodes` in depth-first order, so an internal node's left child is the next node and
//! `right` names the other; a leaf owns `count` consecutive triangles of `tris` (the mesh
//! triangles permuted by the build). Each node also carries the far-field moments of its
//! triangles: the area-weighted normal `n = sum a_t n_t`, its centre `c` (area-weighted
//! centroid), the first moment `m_ij = sum a_t n_ti (c_t - c)_j`, the second moment
//! `q_ijk = sum n_ti int_t (x - c)_j (x - c)_k dA` (Barill et al.'s order-2 expansion), and a
//! radius bounding every corner from `c`. Splits are at the median centroid along the longest axis, so the tree is
//! balanced and deterministic.
//!
//! Memory: every node keeps its box, centre and radius (96 bytes), but only internal nodes keep
//! their moments (344 bytes); a query that takes the expansion of a leaf (about half the nodes)
//! recomputes it from the leaf's few triangles, with the same arithmetic in the same order, so
//! results are the bits a fully stored tree gives, at no measurable cost. [`Bvh::from_vec`]
//! permutes the triangles in place instead of copying them. Together that is about 300 bytes per
//! triangle instead of 470, and no second copy of the triangles while building.

use super::triangle::{self, cross, dot, sub};

/// Triangles per leaf at most.
const LEAF_SIZE: usize = 4;

/// Nodes with more triangles than this store their far-field moments; smaller ones recompute
/// them when a query needs them. At `LEAF_SIZE`, exactly the internal nodes store them: a leaf's
/// are cheap to recompute, while recomputing larger subtrees was seen to slow grids by 15-30%.
const STORED_MIN_TRIS: usize = LEAF_SIZE;

/// `Node::slot` of a node whose moments are not stored.
const NO_SLOT: u32 = u32::MAX;

/// A node's expansion is used when the query is farther than `BETA` times the node radius from
/// its centre (Barill et al. use 2; with the second-order term the error stays near 1e-3).
const BETA: f64 = 2.0;

const INV_4PI: f64 = 1.0 / (4.0 * std::f64::consts::PI);

#[derive(Clone, Copy, Debug)]
struct Node {
    lo: [f64; 3],
    hi: [f64; 3],
    /// Leaf: index of the first triangle in `tris`. Internal: index of the right child.
    first: u32,
    /// Leaf: number of triangles (>= 1). Internal: 0.
    count: u32,
    /// Index into `Bvh::moments`, or [`NO_SLOT`].
    slot: u32,
    /// The centre of the far-field expansion (`Moments::c`) and `Moments::far2`, kept for every
    /// node so a query decides near or far without the moments.
    c: [f64; 3],
    far2: f64,
}

/// Far-field data of one node.
#[derive(Clone, Copy, Debug)]
struct Moments {
    c: [f64; 3],
    /// (BETA * radius)^2.
    far2: f64,
    n: [f64; 3],
    m: [[f64; 3]; 3],
    q: [[[f64; 3]; 3]; 3],
}

/// The hierarchy. Coordinates are whatever frame the triangles were given in.
#[derive(Clone, Debug)]
pub struct Bvh {
    nodes: Vec<Node>,
    moments: Vec<Moments>,
    tris: Vec<[[f64; 3]; 3]>,
    /// Original face index of each entry of `tris`.
    ids: Vec<u32>,
}

struct Item {
    centroid: [f64; 3],
    id: u32,
}

impl Bvh {
    /// Builds the hierarchy over `tris` (face `i` is `tris[i]`). An empty input gives an empty
    /// tree whose winding number is 0 everywhere.
    pub fn new(tris: &[[[f64; 3]; 3]]) -> Bvh {
        Bvh::from_vec(tris.to_vec())
    }

    /// [`Bvh::new`] taking ownership of the triangles, which it permutes in place instead of
    /// copying: the same tree, without a second copy of a large mesh.
    pub fn from_vec(mut tris: Vec<[[f64; 3]; 3]>) -> Bvh {
        let mut bvh = Bvh {
            nodes: Vec::with_capacity(node_count(tris.len())),
            moments: Vec::new(),
            tris: Vec::new(),
            ids: Vec::with_capacity(tris.len()),
        };
        if !tris.is_empty() {
            let mut items: Vec<Item> = tris
                .iter()
                .enumerate()
                .map(|(i, t)| Item {
                    centroid: [
                        (t[0][0] + t[1][0] + t[2][0]) / 3.0,
                        (t[0][1] + t[1][1] + t[2][1]) / 3.0,
                        (t[0][2] + t[1][2] + t[2][2]) / 3.0,
                    ],
                    id: i as u32,
                })
                .collect();
            let mut slots = 0;
            bvh.build(&mut items, &tris, &mut slots);
            drop(items);
            permute(&mut tris, &bvh.ids);
            bvh.tris = tris;
            let zero = Moments {
                c: [0.0; 3],
                far2: 0.0,
                n: [0.0; 3],
                m: [[0.0; 3]; 3],
                q: [[[0.0; 3]; 3]; 3],
            };
            bvh.moments = vec![zero; slots as usize];
            bvh.fill_moments(0);
        }
        bvh
    }

    /// Appends the subtree over `items` to `nodes` (depth first) and its triangles' face ids to
    /// `ids`; internal nodes over more than [`STORED_MIN_TRIS`] triangles get a moment slot.
    fn build(&mut self, items: &mut [Item], src: &[[[f64; 3]; 3]], slots: &mut u32) -> usize {
        let index = self.nodes.len();
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        let mut clo = [f64::INFINITY; 3];
        let mut chi = [f64::NEG_INFINITY; 3];
        for it in items.iter() {
            for v in &src[it.id as usize] {
                for a in 0..3 {
                    lo[a] = lo[a].min(v[a]);
                    hi[a] = hi[a].max(v[a]);
                }
            }
            for a in 0..3 {
                clo[a] = clo[a].min(it.centroid[a]);
                chi[a] = chi[a].max(it.centroid[a]);
            }
        }
        self.nodes.push(Node { lo, hi, first: 0, count: 0, slot: NO_SLOT, c: [0.0; 3], far2: 0.0 });
        if items.len() <= LEAF_SIZE {
            self.nodes[index].first = self.ids.len() as u32;
            self.nodes[index].count = items.len() as u32;
            for it in items.iter() {
                self.ids.push(it.id);
            }
            return index;
        }
        if items.len() > STORED_MIN_TRIS {
            self.nodes[index].slot = *slots;
            *slots += 1;
        }
        let ext = [chi[0] - clo[0], chi[1] - clo[1], chi[2] - clo[2]];
        let axis = if ext[0] >= ext[1] && ext[0] >= ext[2] {
            0
        } else if ext[1] >= ext[2] {
            1
        } else {
            2
        };
        let mid = items.len() / 2;
        // Ties broken by face id keep the build independent of the input permutation's history.
        items.select_nth_unstable_by(mid, |p, q| {
            p.centroid[axis].total_cmp(&q.centroid[axis]).then(p.id.cmp(&q.id))
        });
        let (left, right) = items.split_at_mut(mid);
        self.build(left, src, slots);
        let r = self.build(right, src, slots);
        self.nodes[index].first = r as u32;
        index
    }

    /// Computes the moments of every node bottom-up, keeping the centre and radius of each and
    /// the moments of those with a slot; returns the subtree's moments and total area.
    fn fill_moments(&mut self, n: usize) -> (Moments, f64) {
        let node = self.nodes[n];
        let (mo, area) = if node.count > 0 {
            leaf_moments(&node, self.leaf_tris(&node))
        } else {
            let l = self.fill_moments(n + 1);
            let r = self.fill_moments(node.first as usize);
            combine(&node, l, r)
        };
        self.nodes[n].c = mo.c;
        self.nodes[n].far2 = mo.far2;
        if node.slot != NO_SLOT {
            self.moments[node.slot as usize] = mo;
        }
        (mo, area)
    }

    /// The moments of a subtree without a stored slot, recomputed exactly as
    /// [`Self::fill_moments`] computed them (no node below a node without a slot has one).
    fn subtree_moments(&self, n: usize) -> (Moments, f64) {
        let node = &self.nodes[n];
        if node.count > 0 {
            leaf_moments(node, self.leaf_tris(node))
        } else {
            combine(node, self.subtree_moments(n + 1), self.subtree_moments(node.first as usize))
        }
    }

    #[inline]
    fn leaf_tris(&self, node: &Node) -> &[[[f64; 3]; 3]] {
        &self.tris[node.first as usize..(node.first + node.count) as usize]
    }

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.tris.len()
    }

    /// True for a tree without triangles.
    pub fn is_empty(&self) -> bool {
        self.tris.is_empty()
    }

    /// The generalized winding number at `q`: 1 inside a closed outward-oriented surface, 0
    /// outside, fractional near holes. Nodes far from `q` use a second-order expansion, near
    /// ones the exact solid angles of their triangles.
    pub fn winding_number(&self, q: [f64; 3]) -> f64 {
        if self.nodes.is_empty() {
            return 0.0;
        }
        let mut stack = [0u32; 64];
        let mut sp = 1usize;
        let mut sum = 0.0;
        while sp > 0 {
            sp -= 1;
            let n = stack[sp] as usize;
            let node = &self.nodes[n];
            let d = sub(node.c, q);
            let r2 = dot(d, d);
            if r2 > node.far2 {
                let computed;
                let mo = if node.slot != NO_SLOT {
                    &self.moments[node.slot as usize]
                } else {
                    computed = self.subtree_moments(n).0;
                    &computed
                };
                // Taylor expansion of F(x) = (x - q) / |x - q|^3 about the centre, integrated
                // against n dA. Order 0: n . d / r^3. Order 1: sum_ij dF_i/dx_j m_ij with
                // dF_i/dx_j = delta_ij / r^3 - 3 d_i d_j / r^5. Order 2: half of
                // sum_ijk d2F_i/dx_j dx_k q_ijk with d2F_i/dx_j dx_k =
                // -3 (delta_ij d_k + delta_ik d_j + delta_jk d_i) / r^5 + 15 d_i d_j d_k / r^7.
                let inv_r = 1.0 / r2.sqrt();
                let inv_r3 = inv_r * inv_r * inv_r;
                let inv_r5 = inv_r3 * inv_r * inv_r;
                let inv_r7 = inv_r5 * inv_r * inv_r;
                let (m, qm) = (&mo.m, &mo.q);
                let tr = m[0][0] + m[1][1] + m[2][2];
                let mut dmd = 0.0;
                let (mut qiik, mut qijj, mut qddd) = (0.0, 0.0, 0.0);
                for i in 0..3 {
                    dmd += d[i] * (m[i][0] * d[0] + m[i][1] * d[1] + m[i][2] * d[2]);
                    let qi = &qm[i];
                    qiik += qi[i][0] * d[0] + qi[i][1] * d[1] + qi[i][2] * d[2];
                    qijj += d[i] * (qi[0][0] + qi[1][1] + qi[2][2]);
                    let mut dqd = 0.0;
                    for j in 0..3 {
                        dqd += d[j] * (qi[j][0] * d[0] + qi[j][1] * d[1] + qi[j][2] * d[2]);
                    }
                    qddd += d[i] * dqd;
                }
                sum += dot(mo.n, d) * inv_r3 + tr * inv_r3 - 3.0 * dmd * inv_r5
                    + 0.5 * (-3.0 * inv_r5 * (2.0 * qiik + qijj) + 15.0 * inv_r7 * qddd);
                continue;
            }
            if node.count > 0 {
                let s = node.first as usize;
                for t in &self.tris[s..s + node.count as usize] {
                    sum += triangle::solid_angle(q, t[0], t[1], t[2]);
                }
            } else if sp + 2 <= stack.len() {
                stack[sp] = node.first;
                stack[sp + 1] = (n + 1) as u32;
                sp += 2;
            } else {
                // Unreachable for a median-split tree (depth ~ log2 n), but stay exact if it
                // ever happens.
                sum += self.exact_subtree(n, q);
            }
        }
        sum * INV_4PI
    }

    fn exact_subtree(&self, n: usize, q: [f64; 3]) -> f64 {
        let node = &self.nodes[n];
        if node.count > 0 {
            let s = node.first as usize;
            self.tris[s..s + node.count as usize]
                .iter()
                .map(|t| triangle::solid_angle(q, t[0], t[1], t[2]))
                .sum()
        } else {
            self.exact_subtree(n + 1, q) + self.exact_subtree(node.first as usize, q)
        }
    }

    /// The triangle nearest to `q`: `(squared distance, face index, closest point)`, `None`
    /// for an empty tree. Ties go to the lower face index.
    pub fn nearest(&self, q: [f64; 3]) -> Option<(f64, u32, [f64; 3])> {
        if self.nodes.is_empty() {
            return None;
        }
        let mut best = (f64::INFINITY, u32::MAX, [0.0; 3]);
        let mut stack = [(0u32, 0.0f64); 64];
        let mut sp = 1usize;
        while sp > 0 {
            sp -= 1;
            let (n, lb) = stack[sp];
            if lb > best.0 {
                continue;
            }
            let node = &self.nodes[n as usize];
            if node.count > 0 {
                let s = node.first as usize;
                for k in s..s + node.count as usize {
                    let t = &self.tris[k];
                    let p = triangle::closest_point(q, t[0], t[1], t[2]);
                    let d = sub(q, p);
                    let d2 = dot(d, d);
                    let id = self.ids[k];
                    if d2 < best.0 || (d2 == best.0 && id < best.1) {
                        best = (d2, id, p);
                    }
                }
                continue;
            }
            let l = n + 1;
            let r = node.first;
            let dl = box_dist2(&self.nodes[l as usize], q);
            let dr = box_dist2(&self.nodes[r as usize], q);
            // Push the farther child first so the nearer is visited next.
            let (first, second) = if dl <= dr { ((r, dr), (l, dl)) } else { ((l, dl), (r, dr)) };
            if sp + 2 > stack.len() {
                break;
            }
            if first.1 <= best.0 {
                stack[sp] = first;
                sp += 1;
            }
            if second.1 <= best.0 {
                stack[sp] = second;
                sp += 1;
            }
        }
        Some(best)
    }
}

/// The moments and total area of a leaf's triangles.
fn leaf_moments(node: &Node, tris: &[[[f64; 3]; 3]]) -> (Moments, f64) {
    let mut area = 0.0;
    let mut nsum = [0.0; 3];
    let mut csum = [0.0; 3];
    let mut per: [([f64; 3], [f64; 3]); LEAF_SIZE] = [([0.0; 3], [0.0; 3]); LEAF_SIZE];
    for (k, t) in tris.iter().enumerate() {
        let an = cross(sub(t[1], t[0]), sub(t[2], t[0]));
        let an = [0.5 * an[0], 0.5 * an[1], 0.5 * an[2]];
        let a = triangle::norm(an);
        let ct = [
            (t[0][0] + t[1][0] + t[2][0]) / 3.0,
            (t[0][1] + t[1][1] + t[2][1]) / 3.0,
            (t[0][2] + t[1][2] + t[2][2]) / 3.0,
        ];
        per[k] = (an, ct);
        area += a;
        for i in 0..3 {
            nsum[i] += an[i];
            csum[i] += a * ct[i];
        }
    }
    let c = if area > 0.0 {
        [csum[0] / area, csum[1] / area, csum[2] / area]
    } else {
        mid(node.lo, node.hi)
    };
    let mut m = [[0.0; 3]; 3];
    let mut q = [[[0.0; 3]; 3]; 3];
    for ((an, ct), t) in per.iter().zip(tris) {
        let dc = sub(*ct, c);
        // int_t (x - c)(x - c)^T dA / a_t = dc dc^T + (1/12) sum_v (v - c_t)(v - c_t)^T.
        let mut s2 = [[0.0; 3]; 3];
        for v in t {
            let e = sub(*v, *ct);
            for j in 0..3 {
                for k in 0..3 {
                    s2[j][k] += e[j] * e[k] / 12.0;
                }
            }
        }
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] += an[i] * dc[j];
                for k in 0..3 {
                    q[i][j][k] += an[i] * (dc[j] * dc[k] + s2[j][k]);
                }
            }
        }
    }
    let mut r2: f64 = 0.0;
    for t in tris {
        for v in t {
            let d = sub(*v, c);
            r2 = r2.max(dot(d, d));
        }
    }
    let mo = Moments { c, far2: BETA * BETA * r2, n: nsum, m, q };
    (mo, area)
}

/// The moments and area of an internal node from its children's `(moments, area)`.
fn combine(node: &Node, (ml, al): (Moments, f64), (mr, ar): (Moments, f64)) -> (Moments, f64) {
    let area = al + ar;
    let c = if area > 0.0 {
        let mut c = [0.0; 3];
        for i in 0..3 {
            c[i] = (al * ml.c[i] + ar * mr.c[i]) / area;
        }
        c
    } else {
        mid(node.lo, node.hi)
    };
    let mut nsum = [0.0; 3];
    let mut m = [[0.0; 3]; 3];
    let mut q = [[[0.0; 3]; 3]; 3];
    for child in [ml, mr] {
        // Moments about the child's centre, moved to the parent's: x - c = (x - c') + dc.
        let dc = sub(child.c, c);
        for i in 0..3 {
            nsum[i] += child.n[i];
            for j in 0..3 {
                m[i][j] += child.m[i][j] + child.n[i] * dc[j];
                for k in 0..3 {
                    q[i][j][k] += child.q[i][j][k]
                        + child.m[i][j] * dc[k]
                        + dc[j] * child.m[i][k]
                        + child.n[i] * dc[j] * dc[k];
                }
            }
        }
    }
    // Radius: the smaller of the children's spheres grown to the new centre and the farthest
    // box corner.
    let rad_children = (norm_dist(ml.c, c) + (ml.far2.sqrt() / BETA))
        .max(norm_dist(mr.c, c) + (mr.far2.sqrt() / BETA));
    let mut corner2: f64 = 0.0;
    for a in 0..3 {
        let d = (c[a] - node.lo[a]).abs().max((node.hi[a] - c[a]).abs());
        corner2 += d * d;
    }
    let rad = rad_children.min(corner2.sqrt());
    let mo = Moments { c, far2: BETA * BETA * rad * rad, n: nsum, m, q };
    (mo, area)
}

/// The number of nodes [`Bvh::build`] makes for `n` triangles (the shape depends on `n` only).
fn node_count(n: usize) -> usize {
    // Each level of a median split holds subtrees of at most two sizes, so the memo stays short.
    fn count(n: usize, memo: &mut Vec<(usize, usize)>) -> usize {
        if n <= LEAF_SIZE {
            return usize::from(n > 0);
        }
        if let Some(&(_, c)) = memo.iter().find(|(m, _)| *m == n) {
            return c;
        }
        let c = 1 + count(n / 2, memo) + count(n - n / 2, memo);
        memo.push((n, c));
        c
    }
    count(n, &mut Vec::new())
}

/// Reorders `v` in place so that `v[k]` becomes the old `v[ids[k]]` (`ids` is a permutation).
fn permute<T: Copy>(v: &mut [T], ids: &[u32]) {
    let mut done = vec![false; v.len()];
    for start in 0..v.len() {
        if done[start] {
            continue;
        }
        let first = v[start];
        let mut k = start;
        loop {
            done[k] = true;
            let from = ids[k] as usize;
            if from == start {
                v[k] = first;
                break;
            }
            v[k] = v[from];
            k = from;
        }
    }
}

#[inline]
fn mid(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2])]
}

#[inline]
fn norm_dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    triangle::norm(sub(a, b))
}

#[inline]
fn box_dist2(node: &Node, q: [f64; 3]) -> f64 {
    let mut d2 = 0.0;
    for a in 0..3 {
        let d = (node.lo[a] - q[a]).max(0.0).max(q[a] - node.hi[a]);
        d2 += d * d;
    }
    d2
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An octahedron of radius 1, outward-facing.
    fn octahedron() -> Vec<[[f64; 3]; 3]> {
        let v = [
            [1.0, 0.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
        ];
        let f = [
            [0, 2, 4],
            [2, 1, 4],
            [1, 3, 4],
            [3, 0, 4],
            [2, 0, 5],
            [1, 2, 5],
            [3, 1, 5],
            [0, 3, 5],
        ];
        f.iter().map(|t| [v[t[0]], v[t[1]], v[t[2]]]).collect()
    }

    /// A fine octahedron: each face split `n` x `n` ways, so the tree has depth.
    fn fine_octahedron(n: usize) -> Vec<[[f64; 3]; 3]> {
        let mut out = Vec::new();
        for t in octahedron() {
            let p = |i: usize, j: usize| {
                let (u, v) = (i as f64 / n as f64, j as f64 / n as f64);
                let mut q = [0.0; 3];
                for a in 0..3 {
                    q[a] = t[0][a] + u * (t[1][a] - t[0][a]) + v * (t[2][a] - t[0][a]);
                }
                q
            };
            for i in 0..n {
                for j in 0..n - i {
                    out.push([p(i, j), p(i + 1, j), p(i, j + 1)]);
                    if i + j + 1 < n {
                        out.push([p(i + 1, j), p(i + 1, j + 1), p(i, j + 1)]);
                    }
                }
            }
        }
        out
    }

    #[test]
    fn winding_number_inside_outside() {
        let tris = fine_octahedron(12);
        let bvh = Bvh::new(&tris);
        for (q, want) in [
            ([0.0, 0.0, 0.0], 1.0),
            ([0.2, -0.1, 0.3], 1.0),
            ([0.9, 0.9, 0.9], 0.0),
            ([3.0, 0.0, 0.0], 0.0),
            ([0.0, 0.0, 1.5], 0.0),
        ] {
            let exact: f64 =
                tris.iter().map(|t| triangle::solid_angle(q, t[0], t[1], t[2])).sum::<f64>()
                    * INV_4PI;
            let fast = bvh.winding_number(q);
            assert!((exact - want).abs() < 1e-9, "{q:?}: exact {exact}");
            assert!((fast - exact).abs() < 3e-3, "{q:?}: fast {fast} exact {exact}");
        }
    }

    #[test]
    fn winding_number_matches_brute_force_on_many_points() {
        let tris = fine_octahedron(10);
        let bvh = Bvh::new(&tris);
        let mut worst: f64 = 0.0;
        for i in 0..400 {
            let s = i as f64;
            let q = [(s * 0.37).sin() * 1.3, (s * 0.71).cos() * 1.3, (s * 0.13).sin() * 1.3];
            let exact: f64 =
                tris.iter().map(|t| triangle::solid_angle(q, t[0], t[1], t[2])).sum::<f64>()
                    * INV_4PI;
            worst = worst.max((bvh.winding_number(q) - exact).abs());
        }
        assert!(worst < 3e-3, "worst fast winding number error {worst}");
    }

    /// Moments recomputed on demand are the bits the build computed, for every node, so a query
    /// gives the same answer whether a node's moments are stored or not.
    #[test]
    fn recomputed_moments_are_the_stored_bits() {
        let bvh = Bvh::new(&fine_octahedron(12));
        let bits = |m: &Moments| {
            let mut v = vec![m.far2.to_bits()];
            v.extend(m.c.iter().chain(&m.n).chain(m.m.iter().flatten()).map(|x| x.to_bits()));
            v.extend(m.q.iter().flatten().flatten().map(|x| x.to_bits()));
            v
        };
        let mut stored = 0;
        for (n, node) in bvh.nodes.iter().enumerate() {
            let (mo, _) = bvh.subtree_moments(n);
            assert_eq!(mo.c.map(f64::to_bits), node.c.map(f64::to_bits), "node {n}");
            assert_eq!(mo.far2.to_bits(), node.far2.to_bits(), "node {n}");
            if node.slot != NO_SLOT {
                stored += 1;
                assert_eq!(bits(&mo), bits(&bvh.moments[node.slot as usize]), "node {n}");
            }
        }
        assert_eq!(stored, bvh.moments.len());
        let internal = bvh.nodes.iter().filter(|n| n.count == 0).count();
        assert!(stored > 0 && stored == internal, "{stored} stored, {internal} internal nodes");
    }

    /// The tree keeps the triangles in leaf order, `tris[k]` being face `ids[k]`, and reserves
    /// exactly the nodes it builds.
    #[test]
    fn triangles_are_permuted_in_place_and_nodes_counted() {
        let src = fine_octahedron(9);
        for n in [0, 1, 3, 4, 5, 8, 9, 31, 32, 33, 100, src.len()] {
            let bvh = Bvh::new(&src[..n]);
            assert_eq!(bvh.nodes.len(), node_count(n), "{n} triangles");
            assert_eq!(bvh.tris.len(), n);
            for (k, &id) in bvh.ids.iter().enumerate() {
                assert_eq!(bvh.tris[k], src[id as usize]);
            }
            let mut ids = bvh.ids.clone();
            ids.sort_unstable();
            assert!(
                ids.iter().enumerate().all(|(k, &id)| id as usize == k),
                "{n}: ids not a permutation"
            );
        }
    }

    #[test]
    fn nearest_matches_brute_force() {
        let tris = fine_octahedron(6);
        let bvh = Bvh::new(&tris);
        for i in 0..200 {
            let s = i as f64;
            let q = [(s * 0.3).sin() * 2.0, (s * 0.5).cos() * 2.0, (s * 0.11).sin()];
            let (d2, id, _) = bvh.nearest(q).unwrap();
            let brute = tris
                .iter()
                .map(|t| triangle::distance_squared(q, t[0], t[1], t[2]))
                .fold(f64::INFINITY, f64::min);
            assert!((d2 - brute).abs() < 1e-12, "{d2} vs {brute}");
            let t = tris[id as usize];
            assert!((triangle::distance_squared(q, t[0], t[1], t[2]) - d2).abs() < 1e-12);
        }
        assert!(Bvh::new(&[]).nearest([0.0; 3]).is_none());
        assert_eq!(Bvh::new(&[]).winding_number([0.0; 3]), 0.0);
    }
}

//! The search snapshot: the `hnsw_rs` graph copied into contiguous arrays (vectors, link lists
//! in compressed sparse rows), and the beam search over it with a per-thread visited bitset,
//! packed heap keys and prefetched neighbour rows (see the module comment of [`super`]).

use std::cell::RefCell;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

use super::distance::{Graph, l2_sq};
use super::params::{MAX_M, NB_LAYERS};

/// A read-only copy of the graph laid out for search: node `i` is the `i`-th item inserted. Link
/// lists are stored back to back with offsets (compressed sparse rows), so memory follows the
/// links actually present and a loaded blob can never ask for more than its own size allows.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Flat {
    pub(super) dim: usize,
    /// Links kept on layers >= 1; layer 0 keeps `2m`.
    pub(super) m: usize,
    /// Vectors, `dim` floats per node.
    pub(super) vectors: Vec<f32>,
    pub(super) levels: Vec<u8>,
    /// Layer-0 links of node `i`: `links0[off0[i]..off0[i + 1]]`.
    pub(super) off0: Vec<u32>,
    pub(super) links0: Vec<u32>,
    /// Links of node `i` on layer `l` (1..=level): list `j = up_first[i] + l - 1`, which is
    /// `upper[up_off[j]..up_off[j + 1]]`.
    pub(super) up_first: Vec<u32>,
    pub(super) up_off: Vec<u32>,
    pub(super) upper: Vec<u32>,
    pub(super) entry: u32,
    pub(super) top: u8,
}

impl Flat {
    pub(super) fn empty(dim: usize, m: usize) -> Flat {
        Flat {
            dim,
            m,
            vectors: Vec::new(),
            levels: Vec::new(),
            off0: vec![0],
            links0: Vec::new(),
            up_first: Vec::new(),
            up_off: vec![0],
            upper: Vec::new(),
            entry: 0,
            top: 0,
        }
    }

    pub(super) fn len(&self) -> usize {
        self.levels.len()
    }

    #[inline]
    pub(super) fn vector(&self, i: u32) -> &[f32] {
        let i = i as usize * self.dim;
        &self.vectors[i..i + self.dim]
    }

    #[inline]
    pub(super) fn links0(&self, i: u32) -> &[u32] {
        let i = i as usize;
        &self.links0[self.off0[i] as usize..self.off0[i + 1] as usize]
    }

    /// Links of node `i` on `layer >= 1`; empty above the node's level.
    #[inline]
    pub(super) fn links_upper(&self, i: u32, layer: u8) -> &[u32] {
        if layer == 0 || layer > self.levels[i as usize] {
            return &[];
        }
        let j = self.up_first[i as usize] as usize + layer as usize - 1;
        &self.upper[self.up_off[j] as usize..self.up_off[j + 1] as usize]
    }

    pub(super) fn links(&self, i: u32, layer: u8) -> &[u32] {
        if layer == 0 { self.links0(i) } else { self.links_upper(i, layer) }
    }

    /// Lays out nodes from their levels, vectors and per-layer link lists (already checked); the
    /// entry is the first node on the highest level.
    pub(super) fn assemble(
        dim: usize,
        m: usize,
        vectors: Vec<f32>,
        levels: Vec<u8>,
        lists: Vec<Vec<Vec<u32>>>,
    ) -> Flat {
        let mut f = Flat::empty(dim, m);
        f.off0.reserve(levels.len());
        f.up_first = vec![0; levels.len()];
        for (i, node) in lists.iter().enumerate() {
            f.links0.extend_from_slice(node.first().map(Vec::as_slice).unwrap_or(&[]));
            f.off0.push(f.links0.len() as u32);
            f.up_first[i] = (f.up_off.len() - 1) as u32;
            for layer in 1..=levels[i] as usize {
                f.upper.extend_from_slice(node.get(layer).map(Vec::as_slice).unwrap_or(&[]));
                f.up_off.push(f.upper.len() as u32);
            }
        }
        for (i, &l) in levels.iter().enumerate() {
            if i == 0 || l > f.top {
                f.entry = i as u32;
                f.top = l;
            }
        }
        f.vectors = vectors;
        f.levels = levels;
        f
    }

    /// Copies the graph out of `hnsw_rs`. Node `i` is the point whose `hnsw_rs` data id is `i`.
    pub(super) fn from_graph(g: &Graph, n: usize, dim: usize, m: usize) -> Flat {
        if n == 0 {
            return Flat::empty(dim, m);
        }
        let pi = g.get_point_indexation();
        let mut vectors = vec![0.0f32; n * dim];
        let mut levels = vec![0u8; n];
        let mut lists: Vec<Vec<Vec<u32>>> = vec![Vec::new(); n];
        // The entry point is the first point that reached the top layer; any top-layer node
        // serves, and rank 0 of that layer is the one sequential insertion makes the entry.
        let mut entry = None;
        let top = pi.get_max_level_observed() as usize;
        for layer in 0..NB_LAYERS {
            if pi.get_layer_nb_point(layer) == 0 {
                continue;
            }
            for p in pi.get_layer_iterator(layer) {
                let i = p.get_origin_id();
                if i >= n {
                    continue;
                }
                if layer == top && entry.is_none() {
                    entry = Some(i as u32);
                }
                let lvl = p.get_point_id().0;
                levels[i] = lvl;
                vectors[i * dim..(i + 1) * dim].copy_from_slice(&p.get_v()[..dim]);
                let hood = p.get_neighborhood_id();
                lists[i] = (0..=lvl as usize)
                    .map(|l| {
                        let cap = if l == 0 { 2 * m } else { m };
                        let mut v: Vec<u32> = hood
                            .get(l)
                            .into_iter()
                            .flatten()
                            .map(|nb| nb.d_id)
                            .filter(|&d| d < n && d != i)
                            .map(|d| d as u32)
                            .collect();
                        v.truncate(cap);
                        v
                    })
                    .collect();
            }
        }
        // A link must point to a node present on its layer; `hnsw_rs` keeps this by construction,
        // and the snapshot enforces it so a search can never step onto a missing level.
        for node in lists.iter_mut() {
            for (l, list) in node.iter_mut().enumerate() {
                list.retain(|&d| levels[d as usize] as usize >= l);
            }
        }
        let mut flat = Flat::assemble(dim, m, vectors, levels, lists);
        if let Some(e) = entry {
            flat.entry = e;
            flat.top = flat.levels[e as usize];
        }
        flat
    }

    /// The `k` nearest nodes to `q` with squared distances, nearest first, from a beam of `ef`.
    pub(super) fn search(&self, q: &[f32], k: usize, ef: usize) -> Vec<(u32, f32)> {
        let n = self.len();
        if n == 0 || k == 0 {
            return Vec::new();
        }
        let mut ep = self.entry;
        let mut d_ep = l2_sq(q, self.vector(ep));
        for layer in (1..=self.top).rev() {
            loop {
                let mut moved = false;
                for &nb in self.links_upper(ep, layer) {
                    let d = l2_sq(q, self.vector(nb));
                    if d < d_ep {
                        d_ep = d;
                        ep = nb;
                        moved = true;
                    }
                }
                if !moved {
                    break;
                }
            }
        }
        let ef = ef.max(k);
        SCRATCH.with(|s| {
            let mut s = s.borrow_mut();
            let s = &mut *s;
            s.start(n);
            s.visit(ep);
            s.candidates.push(Reverse(key(d_ep, ep)));
            s.results.push(key(d_ep, ep));
            let mut worst = key(d_ep, ep);
            let mut fresh = [0u32; 2 * MAX_M];
            while let Some(Reverse(c)) = s.candidates.pop() {
                if c > worst && s.results.len() >= ef {
                    break;
                }
                // The next candidate is usually expanded next: start fetching its links now.
                if let Some(Reverse(next)) = s.candidates.peek() {
                    prefetch(self.links0(*next as u32));
                }
                // Unvisited neighbours first, then fetch all their rows at once, then measure:
                // overlapping the cache misses was worth 20% at 100,000 items.
                let mut nf = 0;
                for &nb in self.links0(c as u32) {
                    if s.visit(nb) {
                        fresh[nf] = nb;
                        nf += 1;
                    }
                }
                for &nb in &fresh[..nf] {
                    prefetch(self.vector(nb));
                }
                for &nb in &fresh[..nf] {
                    let kk = key(l2_sq(q, self.vector(nb)), nb);
                    if s.results.len() < ef || kk < worst {
                        s.candidates.push(Reverse(kk));
                        s.results.push(kk);
                        if s.results.len() > ef {
                            s.results.pop();
                        }
                        worst = *s.results.peek().expect("results is not empty");
                    }
                }
            }
            let mut out: Vec<u64> = s.results.drain().collect();
            out.sort_unstable();
            out.truncate(k);
            out.into_iter().map(|kk| (kk as u32, f32::from_bits((kk >> 32) as u32))).collect()
        })
    }
}

/// Packs a non-negative, non-NaN distance and a node into one u64 whose order is the distance
/// order (ties by node): the bits of a non-negative float sort like the float.
#[inline]
pub(super) fn key(d: f32, node: u32) -> u64 {
    ((d.to_bits() as u64) << 32) | node as u64
}

/// Asks the cache for every line of `v` (a hint; it changes no result).
#[inline(always)]
pub(super) fn prefetch<T>(v: &[T]) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        let p = v.as_ptr() as *const i8;
        let bytes = std::mem::size_of_val(v);
        let mut off = 0;
        while off < bytes {
            // SAFETY: a prefetch never faults and reads nothing architecturally; the address
            // lies inside `v`.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(off)) };
            off += 64;
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = v;
}

/// Per-thread search buffers, kept between queries so a search allocates only its answer. The
/// visited set is a bit per node, cleared per query: at 100,000 nodes that is 12.5 KB, which
/// stays in L1 where a stamp array would not.
pub(super) struct Scratch {
    pub(super) visited: Vec<u64>,
    pub(super) candidates: BinaryHeap<Reverse<u64>>,
    pub(super) results: BinaryHeap<u64>,
}

impl Scratch {
    pub(super) fn start(&mut self, n: usize) {
        let words = n.div_ceil(64);
        self.visited.clear();
        self.visited.resize(words, 0);
        self.candidates.clear();
        self.results.clear();
    }

    /// Marks `node` visited; true if it was not before.
    #[inline]
    pub(super) fn visit(&mut self, node: u32) -> bool {
        let (w, b) = ((node / 64) as usize, node % 64);
        let fresh = self.visited[w] & (1 << b) == 0;
        self.visited[w] |= 1 << b;
        fresh
    }
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = const {
        RefCell::new(Scratch {
            visited: Vec::new(),
            candidates: BinaryHeap::new(),
            results: BinaryHeap::new(),
        })
    };
}

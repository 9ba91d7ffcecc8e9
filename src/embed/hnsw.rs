//! The similarity index: an HNSW graph (built by `hnsw_rs`) over fixed-dimension `f32` vectors
//! with `u64` ids, L2 distance, and a byte-blob persistence format that lives inside a database
//! value.
//!
//! # How the pieces fit
//!
//! `hnsw_rs` builds the graph: every [`Index::insert`] and [`Index::insert_batch`] goes through
//! `Hnsw::insert_slice` / `Hnsw::parallel_insert_slice`, with its layer sampling, neighbour
//! selection heuristic and reverse-link updates. Searching does not go through `hnsw_rs`: its
//! search inserts every visited node into a hash map (an `Arc` clone each), allocates two `Arc`s
//! per accepted candidate, takes a `RwLock` per expanded node and compares heap entries through
//! pointers. On 10,000 random 100-d vectors at ef 64 (one thread) it answered 2,040 queries/s with
//! `anndists`' `DistL2` and 2,575 with the kernel below, where the same graph searched here answers
//! 18,500 at the same recall. So the graph is copied, on the first search after a change, into a
//! `Flat` snapshot: vectors in one contiguous array, link lists back to back with offsets, a
//! per-thread visited bitset, and heaps of packed `(distance bits, node)` keys. Each expanded
//! node's unvisited neighbours are gathered first and all their rows prefetched before any distance
//! is computed, so the cache misses overlap (20% more queries/s at 100,000 items). The snapshot
//! holds the links `hnsw_rs` built, so it searches the same graph (with a full greedy descent on
//! the upper layers, where `hnsw_rs` takes one step per layer).
//!
//! Distances are squared L2 inside the search and Euclidean (square-rooted) in every result. One
//! kernel computes them, for the graph build too: sixteen independent lanes, written out for
//! AVX-512 and AVX2 (chosen at run time) and as a portable loop. `anndists`' `DistL2` sums the
//! squares one after another (its SIMD needs the `simdeez_f` feature or nightly), and the
//! compiler's own vectorisation of the portable loop used 2-lane operations. Every variant does
//! the same operations per lane and the same reduction tree, so all give identical bits.
//!
//! # Persistence
//!
//! [`Index::to_bytes`] writes the snapshot in the layout below; [`Index::from_bytes`] validates a
//! blob and rebuilds the snapshot directly, so loading for queries never touches `hnsw_rs` or the
//! file system. The first insert after a load rebuilds the `hnsw_rs` graph from the snapshot: it
//! writes `hnsw_rs`'s own dump files (graph and data, format v4, full mode) into a private
//! temporary directory, reloads them with `HnswIo::load_hnsw`, and deletes the directory. Those
//! files are produced here from already-validated data, because `hnsw_rs`'s loader asserts, calls
//! `process::exit` and allocates whatever length a file names when its input is bad; the call is
//! still wrapped in `catch_unwind`. `hnsw_rs` ties a reloaded graph's lifetime to its `HnswIo`
//! loader, so each such rebuild leaks that loader (a few hundred bytes, once per load-then-insert).
//!
//! The same inserts in the same order, one at a time, give the same bytes: `hnsw_rs` samples
//! levels from a fixed seed and single-threaded insertion has no races. [`Index::insert_batch`]
//! inserts in parallel, and an index that was loaded restarts the level sampler, so neither
//! promises identical bytes to a sequential build that never left memory.
//!
//! # Byte layout (format version 1)
//!
//! All integers and floats are little-endian; offsets in bytes.
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 8 | magic `DXHNSW\0\x1a` |
//! | 8 | 4 | format version, u32 ([`FORMAT_VERSION`]) |
//! | 12 | 4 | dimension `d`, u32 |
//! | 16 | 4 | `m`, u32 |
//! | 20 | 4 | `ef_construction`, u32 |
//! | 24 | 4 | `ef_search`, u32 |
//! | 28 | 8 | item count `n`, u64 |
//! | 36 | 4 | entry node, u32 (0 when `n` is 0) |
//! | 40 | 1 | top layer, u8 (the entry node's level) |
//! | 41 | 8n | ids, u64 each, in node order |
//! | | n | levels, u8 each (0..=15) |
//! | | 4dn | vectors, f32, node after node |
//! | | | layer-0 links of every node: u16 count (at most 2m), then count u32 node numbers |
//! | | | for every node with level >= 1, for each layer 1..=level: u16 count (at most m), then count u32 node numbers |
//! | end-32 | 32 | BLAKE3 hash of every preceding byte |
//!
//! Node numbers are insertion order. A link at layer `l` must name another node whose level is at
//! least `l`; ids are unique; vectors are finite. Anything else is [`IndexError::Corrupt`].
//!
//! Version changes: 1 is the first format.

use std::cell::RefCell;
use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap, HashSet};
use std::io::{BufWriter, Write};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;
use std::sync::OnceLock;

use hnsw_rs::hnsw::Hnsw;
use hnsw_rs::hnswio::HnswIo;

/// The byte format [`Index::to_bytes`] writes and [`Index::from_bytes`] reads; bump it whenever
/// the layout in the module docs changes, and add a line to its version list.
pub const FORMAT_VERSION: u32 = 1;

/// The first bytes of every blob; the trailing `\x1a` stops a blob from passing as text.
const MAGIC: [u8; 8] = *b"DXHNSW\0\x1a";

/// Header bytes before the id array (see the layout table).
const HEADER_LEN: usize = 41;

/// Bytes of the BLAKE3 hash that closes every blob.
const HASH_LEN: usize = 32;

/// The largest vector dimension accepted, so a corrupt header cannot ask for huge rows.
pub const MAX_DIM: usize = 1 << 16;

/// The largest `m`: layer 0 keeps `2m` links and the count is a u16; `hnsw_rs` itself stores `m`
/// as a u8.
pub const MAX_M: usize = 128;

/// Layers `hnsw_rs` allocates (its `NB_LAYER_MAX`); levels run 0..=15.
const NB_LAYERS: usize = 16;

/// The most items one index holds (about 16.7 million): node numbers and link offsets are u32,
/// and with at most 256 links per list the offsets cannot overflow.
pub const MAX_ITEMS: usize = (1 << 24) - 1;

/// Graph and search parameters. `m` and `ef_construction` shape the graph; `ef_search` is the
/// default beam width of [`Index::search`] (at least `k` is always used).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IndexParams {
    /// Links per node on the upper layers; layer 0 keeps `2m`. 2..=[`MAX_M`].
    pub m: usize,
    /// Beam width while inserting.
    pub ef_construction: usize,
    /// Beam width while searching (raised to `k` when smaller).
    pub ef_search: usize,
}

impl Default for IndexParams {
    /// `m` 16 and `ef_construction` 200 (hnswlib's usual setting, and the peer's); `ef_search`
    /// 160, which reaches recall@10 of 0.96 on 10,000 random 100-d Gaussians (a hard case: 0.75 at
    /// 100,000, where 0.95 needs about 1,100). `benches/hnsw.rs` prints the whole curve.
    fn default() -> Self {
        IndexParams { m: 16, ef_construction: 200, ef_search: 160 }
    }
}

/// What can go wrong building, growing or loading an index.
#[non_exhaustive]
#[derive(Debug, thiserror::Error)]
pub enum IndexError {
    /// The parameters or dimension cannot make an index.
    #[error("invalid index parameters: {0}")]
    InvalidParams(String),
    /// A vector's length differs from the index dimension.
    #[error("vector for id {id} has {found} components but the index holds {expected}-d vectors")]
    DimensionMismatch { id: u64, expected: usize, found: usize },
    /// A vector has a NaN or infinite component.
    #[error("vector for id {0} has a NaN or infinite component; embeddings must be finite")]
    NonFinite(u64),
    /// The id is already in the index (or twice in one batch).
    #[error("id {0} is already in the index; remove duplicates or rebuild the index")]
    DuplicateId(u64),
    /// The index cannot hold more items.
    #[error("the index is full ({MAX_ITEMS} items); split the collection")]
    Full,
    /// The blob was written by a format this build does not read.
    #[error(
        "index blob has format version {found}, this build reads version {supported}; rebuild the index"
    )]
    UnsupportedVersion { found: u32, supported: u32 },
    /// The blob is not a valid index.
    #[error("index blob is corrupt ({0}); rebuild the index")]
    Corrupt(String),
    /// Rebuilding the `hnsw_rs` graph after a load failed (temporary files or its loader).
    #[error("could not rebuild the hnsw_rs graph from a loaded index: {0}")]
    Rebuild(String),
}

fn corrupt(what: impl Into<String>) -> IndexError {
    IndexError::Corrupt(what.into())
}

// ---------------------------------------------------------------------------------------------
// Distance kernel

/// Squared Euclidean distance. Sixteen independent partial sums let the compiler use SIMD
/// registers without reassociating floats, so every instruction set gives identical bits.
#[inline(always)]
fn l2_sq_lanes(a: &[f32], b: &[f32]) -> f32 {
    let n = a.len().min(b.len());
    let (ca, ra) = a[..n].as_chunks::<16>();
    let (cb, rb) = b[..n].as_chunks::<16>();
    let mut acc = [0.0f32; 16];
    for (x, y) in ca.iter().zip(cb) {
        for i in 0..16 {
            let d = x[i] - y[i];
            acc[i] += d * d;
        }
    }
    let mut tail = 0.0f32;
    for (x, y) in ra.iter().zip(rb) {
        let d = x - y;
        tail += d * d;
    }
    let mut w = 8;
    while w > 0 {
        for i in 0..w {
            acc[i] += acc[i + w];
        }
        w /= 2;
    }
    acc[0] + tail
}

/// [`l2_sq_lanes`] with the sixteen lanes in two AVX registers (the compiler's own vectorisation
/// of the portable loop used 2-lane operations). Same operations in the same order per lane, and
/// the same reduction tree, so the bits are identical.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn l2_sq_avx2(a: &[f32], b: &[f32]) -> f32 {
    use std::arch::x86_64::*;
    let n = a.len().min(b.len());
    let (ca, ra) = a[..n].as_chunks::<16>();
    let (cb, rb) = b[..n].as_chunks::<16>();
    let mut lo = _mm256_setzero_ps();
    let mut hi = _mm256_setzero_ps();
    for (x, y) in ca.iter().zip(cb) {
        // SAFETY: each load reads 8 floats at offset 0 or 8 of a 16-float array.
        let (x0, x1, y0, y1) = unsafe {
            (
                _mm256_loadu_ps(x.as_ptr()),
                _mm256_loadu_ps(x.as_ptr().add(8)),
                _mm256_loadu_ps(y.as_ptr()),
                _mm256_loadu_ps(y.as_ptr().add(8)),
            )
        };
        let d0 = _mm256_sub_ps(x0, y0);
        let d1 = _mm256_sub_ps(x1, y1);
        lo = _mm256_add_ps(lo, _mm256_mul_ps(d0, d0));
        hi = _mm256_add_ps(hi, _mm256_mul_ps(d1, d1));
    }
    let mut tail = 0.0f32;
    for (x, y) in ra.iter().zip(rb) {
        let d = x - y;
        tail += d * d;
    }
    // The tree of l2_sq_lanes: lane i += lane i+8, then i+4, i+2, i+1.
    let s8 = _mm256_add_ps(lo, hi);
    let s4 = _mm_add_ps(_mm256_castps256_ps128(s8), _mm256_extractf128_ps::<1>(s8));
    let s2 = _mm_add_ps(s4, _mm_movehl_ps(s4, s4));
    let s1 = _mm_add_ss(s2, _mm_shuffle_ps::<0b01>(s2, s2));
    _mm_cvtss_f32(s1) + tail
}

/// [`l2_sq_lanes`] with the sixteen lanes in one AVX-512 register; identical bits again.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn l2_sq_avx512(a: &[f32], b: &[f32]) -> f32 {
    use std::arch::x86_64::*;
    let n = a.len().min(b.len());
    let (ca, ra) = a[..n].as_chunks::<16>();
    let (cb, rb) = b[..n].as_chunks::<16>();
    let mut acc = _mm512_setzero_ps();
    for (x, y) in ca.iter().zip(cb) {
        // SAFETY: each load reads the 16 floats of a 16-float array.
        let (x, y) = unsafe { (_mm512_loadu_ps(x.as_ptr()), _mm512_loadu_ps(y.as_ptr())) };
        let d = _mm512_sub_ps(x, y);
        acc = _mm512_add_ps(acc, _mm512_mul_ps(d, d));
    }
    let mut tail = 0.0f32;
    for (x, y) in ra.iter().zip(rb) {
        let d = x - y;
        tail += d * d;
    }
    let upper = _mm512_shuffle_f32x4::<0b11_10_11_10>(acc, acc); // lanes 8..16 moved down
    let s8 = _mm256_add_ps(_mm512_castps512_ps256(acc), _mm512_castps512_ps256(upper));
    let s4 = _mm_add_ps(_mm256_castps256_ps128(s8), _mm256_extractf128_ps::<1>(s8));
    let s2 = _mm_add_ps(s4, _mm_movehl_ps(s4, s4));
    let s1 = _mm_add_ss(s2, _mm_shuffle_ps::<0b01>(s2, s2));
    _mm_cvtss_f32(s1) + tail
}

/// Squared Euclidean distance between two equal-length slices (the shorter length if not).
#[inline]
fn l2_sq(a: &[f32], b: &[f32]) -> f32 {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU supports AVX-512F, checked just above.
            return unsafe { l2_sq_avx512(a, b) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            return unsafe { l2_sq_avx2(a, b) };
        }
    }
    l2_sq_lanes(a, b)
}

/// The distance `hnsw_rs` builds the graph with: Euclidean, through the same kernel as search.
/// Its type name is written into `hnsw_rs` dump files, which check it on reload.
#[derive(Debug, Default, Clone, Copy)]
pub struct EuclideanF32;

impl hnsw_rs::anndists::dist::Distance<f32> for EuclideanF32 {
    fn eval(&self, va: &[f32], vb: &[f32]) -> f32 {
        l2_sq(va, vb).sqrt()
    }
}

type Graph = Hnsw<'static, f32, EuclideanF32>;

// ---------------------------------------------------------------------------------------------
// Search snapshot

/// A read-only copy of the graph laid out for search: node `i` is the `i`-th item inserted. Link
/// lists are stored back to back with offsets (compressed sparse rows), so memory follows the
/// links actually present and a loaded blob can never ask for more than its own size allows.
#[derive(Debug, Clone, PartialEq)]
struct Flat {
    dim: usize,
    /// Links kept on layers >= 1; layer 0 keeps `2m`.
    m: usize,
    /// Vectors, `dim` floats per node.
    vectors: Vec<f32>,
    levels: Vec<u8>,
    /// Layer-0 links of node `i`: `links0[off0[i]..off0[i + 1]]`.
    off0: Vec<u32>,
    links0: Vec<u32>,
    /// Links of node `i` on layer `l` (1..=level): list `j = up_first[i] + l - 1`, which is
    /// `upper[up_off[j]..up_off[j + 1]]`.
    up_first: Vec<u32>,
    up_off: Vec<u32>,
    upper: Vec<u32>,
    entry: u32,
    top: u8,
}

impl Flat {
    fn empty(dim: usize, m: usize) -> Flat {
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

    fn len(&self) -> usize {
        self.levels.len()
    }

    #[inline]
    fn vector(&self, i: u32) -> &[f32] {
        let i = i as usize * self.dim;
        &self.vectors[i..i + self.dim]
    }

    #[inline]
    fn links0(&self, i: u32) -> &[u32] {
        let i = i as usize;
        &self.links0[self.off0[i] as usize..self.off0[i + 1] as usize]
    }

    /// Links of node `i` on `layer >= 1`; empty above the node's level.
    #[inline]
    fn links_upper(&self, i: u32, layer: u8) -> &[u32] {
        if layer == 0 || layer > self.levels[i as usize] {
            return &[];
        }
        let j = self.up_first[i as usize] as usize + layer as usize - 1;
        &self.upper[self.up_off[j] as usize..self.up_off[j + 1] as usize]
    }

    fn links(&self, i: u32, layer: u8) -> &[u32] {
        if layer == 0 { self.links0(i) } else { self.links_upper(i, layer) }
    }

    /// Lays out nodes from their levels, vectors and per-layer link lists (already checked); the
    /// entry is the first node on the highest level.
    fn assemble(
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
    fn from_graph(g: &Graph, n: usize, dim: usize, m: usize) -> Flat {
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
    fn search(&self, q: &[f32], k: usize, ef: usize) -> Vec<(u32, f32)> {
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
fn key(d: f32, node: u32) -> u64 {
    ((d.to_bits() as u64) << 32) | node as u64
}

/// Asks the cache for every line of `v` (a hint; it changes no result).
#[inline(always)]
fn prefetch<T>(v: &[T]) {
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
struct Scratch {
    visited: Vec<u64>,
    candidates: BinaryHeap<Reverse<u64>>,
    results: BinaryHeap<u64>,
}

impl Scratch {
    fn start(&mut self, n: usize) {
        let words = n.div_ceil(64);
        self.visited.clear();
        self.visited.resize(words, 0);
        self.candidates.clear();
        self.results.clear();
    }

    /// Marks `node` visited; true if it was not before.
    #[inline]
    fn visit(&mut self, node: u32) -> bool {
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

// ---------------------------------------------------------------------------------------------
// The index

/// An HNSW index over `dim`-dimensional `f32` vectors, each with a unique `u64` id.
///
/// `Index` is `Send + Sync`: searches may run from many threads at once; inserts take `&mut self`.
pub struct Index {
    dim: usize,
    params: IndexParams,
    /// Item ids by node number (insertion order).
    ids: Vec<u64>,
    /// Node number of every id.
    nodes: HashMap<u64, u32>,
    /// The `hnsw_rs` graph; `None` after a load, until the first insert rebuilds it.
    graph: Option<Graph>,
    /// The search snapshot, rebuilt from `graph` on the first search after a change.
    flat: OnceLock<Flat>,
}

impl std::fmt::Debug for Index {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Index")
            .field("dim", &self.dim)
            .field("params", &self.params)
            .field("len", &self.ids.len())
            .field("graph_in_memory", &self.graph.is_some())
            .finish()
    }
}

fn check_params(dim: usize, p: &IndexParams) -> Result<(), IndexError> {
    let bad = |s: String| Err(IndexError::InvalidParams(s));
    if dim == 0 || dim > MAX_DIM {
        return bad(format!("dimension {dim} is outside 1..={MAX_DIM}"));
    }
    if p.m < 2 || p.m > MAX_M {
        return bad(format!("m {} is outside 2..={MAX_M}", p.m));
    }
    if p.ef_construction == 0 || p.ef_construction > u32::MAX as usize {
        return bad(format!("ef_construction {} must be at least 1", p.ef_construction));
    }
    if p.ef_search == 0 || p.ef_search > u32::MAX as usize {
        return bad(format!("ef_search {} must be at least 1", p.ef_search));
    }
    Ok(())
}

fn new_graph(p: &IndexParams, expected: usize) -> Graph {
    Hnsw::new(p.m, expected.clamp(1024, 1 << 20), NB_LAYERS, p.ef_construction, EuclideanF32)
}

impl Index {
    /// An empty index.
    ///
    /// # Panics
    ///
    /// If `dim` is 0 or above [`MAX_DIM`], or a parameter is out of range (see
    /// [`Index::try_new`], which returns the error instead).
    pub fn new(dim: usize, params: IndexParams) -> Self {
        match Index::try_new(dim, params) {
            Ok(i) => i,
            Err(e) => panic!("{e}"),
        }
    }

    /// An empty index, or [`IndexError::InvalidParams`].
    pub fn try_new(dim: usize, params: IndexParams) -> Result<Self, IndexError> {
        check_params(dim, &params)?;
        Ok(Index {
            dim,
            params,
            ids: Vec::new(),
            nodes: HashMap::new(),
            graph: Some(new_graph(&params, 0)),
            flat: OnceLock::new(),
        })
    }

    /// The vector dimension.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// The parameters the index was built with.
    pub fn params(&self) -> IndexParams {
        self.params
    }

    /// The number of items.
    pub fn len(&self) -> usize {
        self.ids.len()
    }

    /// True when the index holds no items.
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }

    /// Whether `id` is in the index.
    pub fn contains(&self, id: u64) -> bool {
        self.nodes.contains_key(&id)
    }

    /// Every id, in insertion order.
    pub fn ids(&self) -> Vec<u64> {
        self.ids.clone()
    }

    /// The vector stored for `id` (for consistency checks against the embeddings it came from).
    /// Like a search, the first call after an insert copies the graph into the search snapshot.
    pub fn vector(&self, id: u64) -> Option<&[f32]> {
        let node = *self.nodes.get(&id)?;
        Some(self.flat().vector(node))
    }

    fn check_item(&self, id: u64, v: &[f32]) -> Result<(), IndexError> {
        if v.len() != self.dim {
            return Err(IndexError::DimensionMismatch { id, expected: self.dim, found: v.len() });
        }
        if !v.iter().all(|x| x.is_finite()) {
            return Err(IndexError::NonFinite(id));
        }
        if self.nodes.contains_key(&id) {
            return Err(IndexError::DuplicateId(id));
        }
        Ok(())
    }

    /// The `hnsw_rs` graph, rebuilt from the snapshot first if the index was loaded.
    fn graph_for_insert(&mut self, extra: usize) -> Result<&Graph, IndexError> {
        if self.graph.is_none() {
            let flat = self
                .flat
                .get()
                .ok_or_else(|| IndexError::Rebuild("no snapshot to rebuild from".into()))?;
            let g = if flat.len() == 0 {
                new_graph(&self.params, extra)
            } else {
                graph_from_flat(flat, &self.params)?
            };
            self.graph = Some(g);
        }
        Ok(self.graph.as_ref().expect("graph was just set"))
    }

    /// Adds one item. Errors leave the index unchanged.
    pub fn insert(&mut self, id: u64, v: &[f32]) -> Result<(), IndexError> {
        self.check_item(id, v)?;
        if self.ids.len() >= MAX_ITEMS {
            return Err(IndexError::Full);
        }
        let node = self.ids.len();
        self.graph_for_insert(1)?.insert_slice((v, node));
        self.ids.push(id);
        self.nodes.insert(id, node as u32);
        self.flat = OnceLock::new();
        Ok(())
    }

    /// Adds many items, in parallel on the current rayon pool once the graph has a few hundred
    /// nodes (`hnsw_rs`'s parallel insertion races on the entry point of a nearly empty graph).
    /// The whole batch is checked first: an error leaves the index unchanged.
    pub fn insert_batch(&mut self, items: &[(u64, Vec<f32>)]) -> Result<(), IndexError> {
        let mut batch_ids = HashSet::with_capacity(items.len());
        for (id, v) in items {
            self.check_item(*id, v)?;
            if !batch_ids.insert(*id) {
                return Err(IndexError::DuplicateId(*id));
            }
        }
        if self.ids.len() + items.len() > MAX_ITEMS {
            return Err(IndexError::Full);
        }
        if items.is_empty() {
            return Ok(());
        }
        let base = self.ids.len();
        const SEQUENTIAL_UNTIL: usize = 256;
        let seq = SEQUENTIAL_UNTIL.saturating_sub(base).min(items.len());
        let g = self.graph_for_insert(items.len())?;
        for (j, (_, v)) in items[..seq].iter().enumerate() {
            g.insert_slice((v.as_slice(), base + j));
        }
        let rest: Vec<(&[f32], usize)> = items[seq..]
            .iter()
            .enumerate()
            .map(|(j, (_, v))| (v.as_slice(), base + seq + j))
            .collect();
        if !rest.is_empty() {
            g.parallel_insert_slice(&rest);
        }
        for (j, (id, _)) in items.iter().enumerate() {
            self.ids.push(*id);
            self.nodes.insert(*id, (base + j) as u32);
        }
        self.flat = OnceLock::new();
        Ok(())
    }

    fn flat(&self) -> &Flat {
        self.flat.get_or_init(|| match &self.graph {
            Some(g) => Flat::from_graph(g, self.ids.len(), self.dim, self.params.m),
            // A loaded index always has its snapshot set; this arm is for completeness.
            None => Flat::empty(self.dim, self.params.m),
        })
    }

    /// The `k` nearest items to `q` as `(id, Euclidean distance)`, nearest first, with the beam
    /// width `params().ef_search`. Distances are true (square-rooted) L2 distances. A query of
    /// the wrong length or with a non-finite component finds nothing.
    ///
    /// The first search after inserts copies the graph into the search snapshot (about 25 ms at
    /// 10,000 items of 100-d, 0.3 s at 100,000); later searches, and every search on an index
    /// from [`Index::from_bytes`], reuse it.
    pub fn search(&self, q: &[f32], k: usize) -> Vec<(u64, f32)> {
        self.search_with_ef(q, k, self.params.ef_search)
    }

    /// [`Index::search`] with an explicit beam width `ef` (raised to `k` when smaller): larger is
    /// slower and finds more of the true neighbours.
    pub fn search_with_ef(&self, q: &[f32], k: usize, ef: usize) -> Vec<(u64, f32)> {
        if q.len() != self.dim || !q.iter().all(|x| x.is_finite()) {
            return Vec::new();
        }
        self.flat()
            .search(q, k, ef)
            .into_iter()
            .map(|(node, d2)| (self.ids[node as usize], d2.sqrt()))
            .collect()
    }

    /// The whole index as one blob (layout in the module docs), for a database value.
    pub fn to_bytes(&self) -> Vec<u8> {
        encode(self.flat(), &self.ids, &self.params)
    }

    /// Reads a blob written by [`Index::to_bytes`]. The input is untrusted: anything malformed is
    /// an `Err` (never a panic), and sizes are checked against the blob before allocating.
    pub fn from_bytes(b: &[u8]) -> Result<Index, IndexError> {
        let (flat, ids, nodes, params) = decode(b)?;
        let index = Index { dim: flat.dim, params, ids, nodes, graph: None, flat: OnceLock::new() };
        let _ = index.flat.set(flat);
        Ok(index)
    }
}

// ---------------------------------------------------------------------------------------------
// Blob encoding

fn encode(flat: &Flat, ids: &[u64], p: &IndexParams) -> Vec<u8> {
    let n = flat.len();
    let links = flat.links0.len() + flat.upper.len();
    let lists = n + flat.up_off.len() - 1;
    let mut out =
        Vec::with_capacity(HEADER_LEN + n * (9 + 4 * flat.dim) + 2 * lists + 4 * links + HASH_LEN);
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(flat.dim as u32).to_le_bytes());
    out.extend_from_slice(&(p.m as u32).to_le_bytes());
    out.extend_from_slice(&(p.ef_construction as u32).to_le_bytes());
    out.extend_from_slice(&(p.ef_search as u32).to_le_bytes());
    out.extend_from_slice(&(n as u64).to_le_bytes());
    out.extend_from_slice(&flat.entry.to_le_bytes());
    out.push(flat.top);
    debug_assert_eq!(out.len(), HEADER_LEN);
    for id in ids {
        out.extend_from_slice(&id.to_le_bytes());
    }
    out.extend_from_slice(&flat.levels);
    for x in &flat.vectors {
        out.extend_from_slice(&x.to_le_bytes());
    }
    let push_list = |out: &mut Vec<u8>, l: &[u32]| {
        out.extend_from_slice(&(l.len() as u16).to_le_bytes());
        for x in l {
            out.extend_from_slice(&x.to_le_bytes());
        }
    };
    for i in 0..n as u32 {
        push_list(&mut out, flat.links0(i));
    }
    for i in 0..n as u32 {
        for layer in 1..=flat.levels[i as usize] {
            push_list(&mut out, flat.links_upper(i, layer));
        }
    }
    let hash = blake3::hash(&out);
    out.extend_from_slice(hash.as_bytes());
    out
}

/// A bounds-checked little-endian reader over a blob.
struct Reader<'a> {
    b: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], IndexError> {
        if self.b.len() - self.pos < n {
            return Err(corrupt(format!("truncated in {what}")));
        }
        let s = &self.b[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    fn u8(&mut self, what: &str) -> Result<u8, IndexError> {
        Ok(self.take(1, what)?[0])
    }
    fn u16(&mut self, what: &str) -> Result<u16, IndexError> {
        Ok(u16::from_le_bytes(self.take(2, what)?.try_into().expect("2 bytes")))
    }
    fn u32(&mut self, what: &str) -> Result<u32, IndexError> {
        Ok(u32::from_le_bytes(self.take(4, what)?.try_into().expect("4 bytes")))
    }
    fn u64(&mut self, what: &str) -> Result<u64, IndexError> {
        Ok(u64::from_le_bytes(self.take(8, what)?.try_into().expect("8 bytes")))
    }
    fn remaining(&self) -> usize {
        self.b.len() - self.pos
    }
}

/// What a blob holds: the snapshot, ids by node, node by id, parameters.
type Decoded = (Flat, Vec<u64>, HashMap<u64, u32>, IndexParams);

fn decode(b: &[u8]) -> Result<Decoded, IndexError> {
    if b.len() < MAGIC.len() + 4 || b[..MAGIC.len()] != MAGIC {
        return Err(corrupt("not an index blob (bad magic)"));
    }
    let version = u32::from_le_bytes(b[8..12].try_into().expect("4 bytes"));
    if version != FORMAT_VERSION {
        return Err(IndexError::UnsupportedVersion { found: version, supported: FORMAT_VERSION });
    }
    if b.len() < HEADER_LEN + HASH_LEN {
        return Err(corrupt("truncated header"));
    }
    let (body, hash) = b.split_at(b.len() - HASH_LEN);
    if blake3::hash(body).as_bytes() != hash {
        return Err(corrupt("checksum mismatch"));
    }
    // From here on the bytes are as written, unless someone forged the hash: every size is still
    // checked against the blob before it is allocated, and every link before it is stored.
    let mut r = Reader { b: body, pos: 12 };
    let dim = r.u32("header")? as usize;
    let m = r.u32("header")? as usize;
    let ef_construction = r.u32("header")? as usize;
    let ef_search = r.u32("header")? as usize;
    let params = IndexParams { m, ef_construction, ef_search };
    check_params(dim, &params).map_err(|e| corrupt(format!("header: {e}")))?;
    let n64 = r.u64("header")?;
    let entry = r.u32("header")?;
    let top = r.u8("header")?;
    let per_node = 8 + 1 + 4 * dim + 2;
    if n64 > MAX_ITEMS as u64
        || (n64 as usize).checked_mul(per_node).is_none_or(|s| s > r.remaining())
    {
        return Err(corrupt(format!("item count {n64} does not fit the blob")));
    }
    let n = n64 as usize;
    let mut ids = Vec::with_capacity(n);
    let mut nodes = HashMap::with_capacity(n);
    for (i, c) in r.take(8 * n, "ids")?.chunks_exact(8).enumerate() {
        let id = u64::from_le_bytes(c.try_into().expect("8 bytes"));
        if nodes.insert(id, i as u32).is_some() {
            return Err(corrupt(format!("id {id} appears twice")));
        }
        ids.push(id);
    }
    let levels = r.take(n, "levels")?.to_vec();
    if let Some(l) = levels.iter().find(|&&l| l as usize >= NB_LAYERS) {
        return Err(corrupt(format!("level {l} above {}", NB_LAYERS - 1)));
    }
    if n == 0 && (entry != 0 || top != 0) {
        return Err(corrupt("an empty index names an entry node"));
    }
    if n > 0 && levels.get(entry as usize) != Some(&top) {
        return Err(corrupt(format!("entry node {entry} is not on the top layer {top}")));
    }
    if levels.iter().any(|&l| l > top) {
        return Err(corrupt("a node lies above the top layer"));
    }
    let vectors: Vec<f32> = r
        .take(4 * dim * n, "vectors")?
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
        .collect();
    if let Some(pos) = vectors.iter().position(|x| !x.is_finite()) {
        return Err(corrupt(format!("vector of node {} is not finite", pos / dim)));
    }
    // Appends one list to `out`, checking its length and every node it names.
    let read_list =
        |r: &mut Reader, out: &mut Vec<u32>, i: usize, layer: usize| -> Result<(), IndexError> {
            let cap = if layer == 0 { 2 * m } else { m };
            let c = r.u16("links")? as usize;
            if c > cap {
                return Err(corrupt(format!(
                    "node {i} has {c} links on layer {layer}, more than {cap}"
                )));
            }
            for x in r.take(4 * c, "links")?.chunks_exact(4) {
                let d = u32::from_le_bytes(x.try_into().expect("4 bytes"));
                match levels.get(d as usize) {
                    Some(&l) if d as usize != i && l as usize >= layer => out.push(d),
                    _ => {
                        return Err(corrupt(format!(
                            "node {i} links to invalid node {d} on layer {layer}"
                        )));
                    }
                }
            }
            Ok(())
        };
    let mut off0 = Vec::with_capacity(n + 1);
    off0.push(0);
    let mut links0 = Vec::new();
    for i in 0..n {
        read_list(&mut r, &mut links0, i, 0)?;
        off0.push(links0.len() as u32);
    }
    let mut up_first = vec![0u32; n];
    let mut up_off = vec![0];
    let mut upper = Vec::new();
    for i in 0..n {
        up_first[i] = (up_off.len() - 1) as u32;
        for layer in 1..=levels[i] as usize {
            read_list(&mut r, &mut upper, i, layer)?;
            up_off.push(upper.len() as u32);
        }
    }
    if r.remaining() != 0 {
        return Err(corrupt(format!("{} unexpected bytes after the links", r.remaining())));
    }
    let flat = Flat { dim, m, vectors, levels, off0, links0, up_first, up_off, upper, entry, top };
    Ok((flat, ids, nodes, params))
}

// ---------------------------------------------------------------------------------------------
// Rebuilding the hnsw_rs graph after a load

// Magic numbers of `hnsw_rs` 0.3 dump files (`hnswio.rs`: MAGICDESCR_4, MAGICLAYER, MAGICPOINT,
// MAGICDATAP). Its files are native-endian.
const RS_MAGIC_DESCR_4: u32 = 0x002a_6779;
const RS_MAGIC_LAYER: u32 = 0x000a_676f;
const RS_MAGIC_POINT: u32 = 0x000a_678f;
const RS_MAGIC_DATA: u32 = 0xa67f_0000;
const RS_BASENAME: &str = "index";

/// Writes the snapshot as `hnsw_rs` dump files (`index.hnsw.graph`, `index.hnsw.data`) in `dir`.
fn write_rs_dump(flat: &Flat, p: &IndexParams, dir: &Path) -> std::io::Result<()> {
    let n = flat.len();
    // hnsw_rs numbers a point by (level, rank within that level), in node order here.
    let mut rank = vec![0i32; n];
    let mut by_level: Vec<Vec<u32>> = vec![Vec::new(); NB_LAYERS];
    for (i, (&l, r)) in flat.levels.iter().zip(rank.iter_mut()).enumerate() {
        *r = by_level[l as usize].len() as i32;
        by_level[l as usize].push(i as u32);
    }
    let file = |ext: &str| std::fs::File::create(dir.join(format!("{RS_BASENAME}.hnsw.{ext}")));
    let mut g = BufWriter::new(file("graph")?);
    let mut d = BufWriter::new(file("data")?);
    // Description. The level scale is the factor hnsw_rs multiplies 1/ln(m) by on reload.
    g.write_all(&RS_MAGIC_DESCR_4.to_ne_bytes())?;
    g.write_all(&[1u8, p.m as u8])?; // full dump mode, max_nb_connection
    g.write_all(&1.0f64.to_ne_bytes())?;
    g.write_all(&[NB_LAYERS as u8])?;
    g.write_all(&p.ef_construction.to_ne_bytes())?;
    g.write_all(&n.to_ne_bytes())?;
    g.write_all(&flat.dim.to_ne_bytes())?;
    for name in [std::any::type_name::<EuclideanF32>(), std::any::type_name::<f32>()] {
        g.write_all(&name.len().to_ne_bytes())?;
        g.write_all(name.as_bytes())?;
    }
    d.write_all(&RS_MAGIC_DATA.to_ne_bytes())?;
    d.write_all(&flat.dim.to_ne_bytes())?;
    // Layers, then the entry point.
    g.write_all(&[NB_LAYERS as u8])?;
    for (l, nodes) in by_level.iter().enumerate() {
        g.write_all(&RS_MAGIC_LAYER.to_ne_bytes())?;
        g.write_all(&nodes.len().to_ne_bytes())?;
        for &i in nodes {
            g.write_all(&RS_MAGIC_POINT.to_ne_bytes())?;
            g.write_all(&(i as usize).to_ne_bytes())?;
            g.write_all(&[l as u8])?;
            g.write_all(&rank[i as usize].to_ne_bytes())?;
            let v = flat.vector(i);
            for layer in 0..NB_LAYERS {
                let links = if layer <= l { flat.links(i, layer as u8) } else { &[] };
                g.write_all(&links.len().to_ne_bytes())?;
                for &nb in links {
                    g.write_all(&(nb as usize).to_ne_bytes())?;
                    g.write_all(&[flat.levels[nb as usize]])?;
                    g.write_all(&rank[nb as usize].to_ne_bytes())?;
                    g.write_all(&l2_sq(v, flat.vector(nb)).sqrt().to_ne_bytes())?;
                }
            }
            d.write_all(&RS_MAGIC_DATA.to_ne_bytes())?;
            d.write_all(&(i as u64).to_ne_bytes())?;
            d.write_all(&((4 * flat.dim) as u64).to_ne_bytes())?;
            for x in v {
                d.write_all(&x.to_ne_bytes())?;
            }
        }
    }
    let e = flat.entry as usize;
    g.write_all(&e.to_ne_bytes())?;
    g.write_all(&[flat.levels[e]])?;
    g.write_all(&rank[e].to_ne_bytes())?;
    g.into_inner().map_err(|e| e.into_error())?.sync_all()?;
    d.into_inner().map_err(|e| e.into_error())?.sync_all()?;
    Ok(())
}

/// Rebuilds a `hnsw_rs` graph holding exactly the snapshot's nodes and links.
fn graph_from_flat(flat: &Flat, p: &IndexParams) -> Result<Graph, IndexError> {
    let rebuild = |e: &dyn std::fmt::Display| IndexError::Rebuild(e.to_string());
    let dir = tempfile::Builder::new().prefix("dexnet-hnsw-").tempdir().map_err(|e| rebuild(&e))?;
    write_rs_dump(flat, p, dir.path()).map_err(|e| rebuild(&e))?;
    // hnsw_rs ties the graph's lifetime to the loader (for its optional mmap); leaking the loader
    // is the safe way to get a 'static graph without mmap.
    let io: &'static mut HnswIo = Box::leak(Box::new(HnswIo::new(dir.path(), RS_BASENAME)));
    let loaded = catch_unwind(AssertUnwindSafe(move || {
        let io = io; // moved out, so the closure is FnOnce and the borrow may be 'static
        io.load_hnsw::<f32, EuclideanF32>()
    }));
    let mut g = match loaded {
        Ok(Ok(g)) => g,
        Ok(Err(e)) => return Err(rebuild(&e)),
        Err(_) => return Err(IndexError::Rebuild("hnsw_rs panicked while loading".into())),
    };
    // Loading turns candidate extension on; new graphs (and hence this index) build without it.
    g.set_extend_candidates(false);
    if g.get_nb_point() != flat.len() {
        return Err(IndexError::Rebuild(format!(
            "hnsw_rs loaded {} points, expected {}",
            g.get_nb_point(),
            flat.len()
        )));
    }
    drop(dir);
    Ok(g)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A seeded xorshift generator of roughly standard normal values (sum of uniforms).
    struct Rng(u64);
    impl Rng {
        fn next_u64(&mut self) -> u64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            self.0
        }
        fn unit(&mut self) -> f32 {
            (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
        }
        fn normal(&mut self) -> f32 {
            (0..4).map(|_| self.unit()).sum::<f32>() - 2.0
        }
        fn vector(&mut self, dim: usize) -> Vec<f32> {
            (0..dim).map(|_| self.normal()).collect()
        }
    }

    fn data(seed: u64, n: usize, dim: usize) -> Vec<(u64, Vec<f32>)> {
        let mut r = Rng(seed);
        (0..n).map(|i| (1000 + 7 * i as u64, r.vector(dim))).collect()
    }

    fn brute(items: &[(u64, Vec<f32>)], q: &[f32], k: usize) -> Vec<(u64, f32)> {
        let mut all: Vec<(u64, f32)> = items
            .iter()
            .map(|(id, v)| {
                let d: f64 = v.iter().zip(q).map(|(a, b)| ((a - b) as f64).powi(2)).sum();
                (*id, d.sqrt() as f32)
            })
            .collect();
        all.sort_by(|a, b| a.1.total_cmp(&b.1));
        all.truncate(k);
        all
    }

    fn build(items: &[(u64, Vec<f32>)], dim: usize) -> Index {
        let mut index = Index::new(dim, IndexParams::default());
        for (id, v) in items {
            index.insert(*id, v).unwrap();
        }
        index
    }

    fn recall(index: &Index, items: &[(u64, Vec<f32>)], queries: &[Vec<f32>], ef: usize) -> f64 {
        let mut hit = 0usize;
        for q in queries {
            let truth: Vec<u64> = brute(items, q, 10).into_iter().map(|x| x.0).collect();
            let found = index.search_with_ef(q, 10, ef);
            assert_eq!(found.len(), 10);
            hit += found.iter().filter(|(id, _)| truth.contains(id)).count();
        }
        hit as f64 / (10 * queries.len()) as f64
    }

    #[test]
    fn kernels_agree_bit_for_bit() {
        let mut r = Rng(3);
        for dim in [1, 7, 15, 16, 17, 31, 32, 100, 129, 512] {
            for scale in [1e-3f32, 1.0, 1e4] {
                let a: Vec<f32> = r.vector(dim).iter().map(|x| x * scale).collect();
                let b: Vec<f32> = r.vector(dim).iter().map(|x| x * scale).collect();
                let exact: f64 = a.iter().zip(&b).map(|(x, y)| ((x - y) as f64).powi(2)).sum();
                let lanes = l2_sq_lanes(&a, &b);
                assert!((lanes as f64 - exact).abs() <= 1e-5 * exact, "{dim}: {lanes} vs {exact}");
                assert_eq!(l2_sq(&a, &b).to_bits(), lanes.to_bits());
                #[cfg(target_arch = "x86_64")]
                {
                    if std::arch::is_x86_feature_detected!("avx2") {
                        // SAFETY: AVX2 is present, checked just above.
                        assert_eq!(unsafe { l2_sq_avx2(&a, &b) }.to_bits(), lanes.to_bits());
                    }
                    if std::arch::is_x86_feature_detected!("avx512f") {
                        // SAFETY: AVX-512F is present, checked just above.
                        assert_eq!(unsafe { l2_sq_avx512(&a, &b) }.to_bits(), lanes.to_bits());
                    }
                }
            }
        }
        assert_eq!(l2_sq(&[], &[]), 0.0);
    }

    #[test]
    fn matches_brute_force_on_a_small_set() {
        let dim = 24;
        let items = data(11, 500, dim);
        let index = build(&items, dim);
        assert_eq!(index.len(), 500);
        let queries: Vec<Vec<f32>> = (0..60).map(|i| Rng(900 + i).vector(dim)).collect();
        assert!(recall(&index, &items, &queries, 200) >= 0.99);
        // Distances are Euclidean (not squared) and agree with brute force.
        let q = &queries[0];
        let truth = brute(&items, q, 10);
        let found = index.search_with_ef(q, 10, 400);
        for ((ti, td), (fi, fd)) in truth.iter().zip(&found) {
            assert_eq!(ti, fi);
            assert!((td - fd).abs() <= 1e-4 * td.max(1.0), "{td} vs {fd}");
        }
        // Every stored vector finds itself first, at distance 0.
        for (id, v) in items.iter().step_by(25) {
            let top = index.search(v, 1);
            assert_eq!(top[0], (*id, 0.0));
        }
    }

    #[test]
    fn batch_insert_finds_the_same_neighbours() {
        let dim = 16;
        let items = data(5, 2000, dim);
        let mut index = Index::new(dim, IndexParams::default());
        index.insert_batch(&items[..1500]).unwrap();
        index.insert_batch(&items[1500..]).unwrap();
        assert_eq!(index.len(), 2000);
        assert_eq!(index.ids(), items.iter().map(|x| x.0).collect::<Vec<_>>());
        let queries: Vec<Vec<f32>> = (0..50).map(|i| Rng(77 + i).vector(dim)).collect();
        assert!(recall(&index, &items, &queries, 200) >= 0.98);
    }

    #[test]
    fn round_trip_gives_identical_results_and_bytes() {
        let dim = 20;
        let items = data(21, 800, dim);
        let index = build(&items, dim);
        let bytes = index.to_bytes();
        let back = Index::from_bytes(&bytes).unwrap();
        assert_eq!(back.len(), index.len());
        assert_eq!(back.ids(), index.ids());
        assert_eq!(back.params(), index.params());
        assert_eq!(back.to_bytes(), bytes);
        for i in 0..40 {
            let q = Rng(500 + i).vector(dim);
            assert_eq!(index.search(&q, 10), back.search(&q, 10));
        }
        for (id, v) in &items {
            assert_eq!(back.vector(*id), Some(v.as_slice()));
        }
        assert_eq!(back.vector(1), None);
    }

    #[test]
    fn same_inserts_give_same_bytes() {
        let items = data(8, 300, 12);
        assert_eq!(build(&items, 12).to_bytes(), build(&items, 12).to_bytes());
    }

    #[test]
    fn grows_after_a_reload() {
        let dim = 16;
        let items = data(31, 1200, dim);
        let first = build(&items[..700], dim);
        let mut index = Index::from_bytes(&first.to_bytes()).unwrap();
        for (id, v) in &items[700..1000] {
            index.insert(*id, v).unwrap();
        }
        index.insert_batch(&items[1000..]).unwrap();
        assert_eq!(index.len(), 1200);
        assert_eq!(index.ids(), items.iter().map(|x| x.0).collect::<Vec<_>>());
        for (id, v) in items.iter().step_by(37) {
            assert_eq!(index.search(v, 1)[0], (*id, 0.0));
        }
        let queries: Vec<Vec<f32>> = (0..50).map(|i| Rng(4000 + i).vector(dim)).collect();
        assert!(recall(&index, &items, &queries, 200) >= 0.98);
        // And once more through bytes.
        let again = Index::from_bytes(&index.to_bytes()).unwrap();
        assert_eq!(again.search(&queries[0], 10), index.search(&queries[0], 10));
    }

    #[test]
    fn empty_index_round_trips_and_grows() {
        let index = Index::new(8, IndexParams::default());
        assert!(index.search(&[0.0; 8], 5).is_empty());
        let mut back = Index::from_bytes(&index.to_bytes()).unwrap();
        assert!(back.is_empty());
        back.insert(9, &[1.0; 8]).unwrap();
        back.insert(10, &[2.0; 8]).unwrap();
        assert_eq!(back.search(&[1.9; 8], 2).iter().map(|x| x.0).collect::<Vec<_>>(), vec![10, 9]);
    }

    #[test]
    fn rejects_bad_items_without_changing_the_index() {
        let mut index = Index::new(4, IndexParams::default());
        index.insert(1, &[0.0, 1.0, 2.0, 3.0]).unwrap();
        assert!(matches!(
            index.insert(2, &[0.0; 3]),
            Err(IndexError::DimensionMismatch { id: 2, expected: 4, found: 3 })
        ));
        assert!(matches!(index.insert(1, &[0.0; 4]), Err(IndexError::DuplicateId(1))));
        assert!(matches!(
            index.insert(3, &[0.0, f32::NAN, 0.0, 0.0]),
            Err(IndexError::NonFinite(3))
        ));
        let batch = vec![(4, vec![0.0; 4]), (5, vec![1.0; 4]), (4, vec![2.0; 4])];
        assert!(matches!(index.insert_batch(&batch), Err(IndexError::DuplicateId(4))));
        assert_eq!(index.ids(), vec![1]);
        assert!(index.search(&[f32::NAN; 4], 1).is_empty());
        assert!(index.search(&[0.0; 5], 1).is_empty());
        assert!(matches!(
            Index::try_new(4, IndexParams { m: 1, ..IndexParams::default() }),
            Err(IndexError::InvalidParams(_))
        ));
        assert!(matches!(
            Index::try_new(0, IndexParams::default()),
            Err(IndexError::InvalidParams(_))
        ));
    }

    #[test]
    fn corrupt_and_truncated_blobs_are_errors() {
        let dim = 8;
        let index = build(&data(41, 200, dim), dim);
        let bytes = index.to_bytes();
        let mut r = Rng(0x5eed);
        for _ in 0..300 {
            let mut b = bytes.clone();
            let pos = (r.next_u64() % b.len() as u64) as usize;
            b[pos] ^= 1 + (r.next_u64() % 255) as u8;
            assert!(Index::from_bytes(&b).is_err(), "flip at {pos} was accepted");
        }
        for _ in 0..200 {
            let len = (r.next_u64() % bytes.len() as u64) as usize;
            assert!(Index::from_bytes(&bytes[..len]).is_err(), "truncation to {len} was accepted");
        }
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(Index::from_bytes(&longer).is_err());
        assert!(Index::from_bytes(&[]).is_err());
        let mut newer = bytes.clone();
        newer[8] = 2;
        assert!(matches!(
            Index::from_bytes(&newer),
            Err(IndexError::UnsupportedVersion { found: 2, supported: 1 })
        ));
    }

    /// Re-hashes a modified body so the structural checks, not the checksum, must catch it.
    fn rehash(mut b: Vec<u8>) -> Vec<u8> {
        let body = b.len() - HASH_LEN;
        let h = blake3::hash(&b[..body]);
        b[body..].copy_from_slice(h.as_bytes());
        b
    }

    #[test]
    fn crafted_blobs_with_valid_checksums_are_errors() {
        let dim = 8;
        let index = build(&data(42, 100, dim), dim);
        let bytes = index.to_bytes();
        let set = |b: &[u8], at: usize, v: &[u8]| {
            let mut b = b.to_vec();
            b[at..at + v.len()].copy_from_slice(v);
            rehash(b)
        };
        // A huge item count must fail before allocating.
        assert!(Index::from_bytes(&set(&bytes, 28, &u64::MAX.to_le_bytes())).is_err());
        assert!(Index::from_bytes(&set(&bytes, 28, &(1u64 << 31).to_le_bytes())).is_err());
        // Huge dimension, bad m, entry off the top layer, out-of-range level.
        assert!(Index::from_bytes(&set(&bytes, 12, &u32::MAX.to_le_bytes())).is_err());
        assert!(Index::from_bytes(&set(&bytes, 16, &0u32.to_le_bytes())).is_err());
        assert!(Index::from_bytes(&set(&bytes, 36, &100u32.to_le_bytes())).is_err());
        assert!(Index::from_bytes(&set(&bytes, 40, &[15])).is_err());
        let levels = HEADER_LEN + 8 * 100;
        assert!(Index::from_bytes(&set(&bytes, levels, &[200])).is_err());
        // A duplicate id, a NaN component, a link out of range.
        assert!(
            Index::from_bytes(&set(&bytes, HEADER_LEN + 8, &bytes[HEADER_LEN..HEADER_LEN + 8]))
                .is_err()
        );
        let vectors = levels + 100;
        assert!(Index::from_bytes(&set(&bytes, vectors, &f32::NAN.to_le_bytes())).is_err());
        let links = vectors + 4 * dim * 100;
        assert!(Index::from_bytes(&set(&bytes, links + 2, &999u32.to_le_bytes())).is_err());
        assert!(Index::from_bytes(&set(&bytes, links, &u16::MAX.to_le_bytes())).is_err());
        // Seeded random overwrites with a valid checksum: errors or a usable index, never a panic.
        let mut r = Rng(99);
        for _ in 0..300 {
            let mut b = bytes.clone();
            let pos = 8 + (r.next_u64() % (b.len() - 8 - HASH_LEN) as u64) as usize;
            b[pos] = r.next_u64() as u8;
            if let Ok(i) = Index::from_bytes(&rehash(b)) {
                let _ = i.search(&[0.0; 8], 5);
            }
        }
    }

    #[test]
    fn index_is_send_and_sync() {
        fn check<T: Send + Sync>() {}
        check::<Index>();
    }
}

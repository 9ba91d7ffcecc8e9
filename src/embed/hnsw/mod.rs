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
//! The byte layout is in [`codec`].

mod codec;
mod distance;
mod dump;
mod flat;
mod params;
#[cfg(test)]
mod tests;

use std::collections::{HashMap, HashSet};
use std::sync::OnceLock;

use hnsw_rs::hnsw::Hnsw;

use codec::{decode, encode};
use distance::Graph;
use dump::graph_from_flat;
use flat::Flat;
use params::{NB_LAYERS, check_params};

pub use distance::EuclideanF32;
pub use params::{FORMAT_VERSION, IndexError, IndexParams, MAX_DIM, MAX_ITEMS, MAX_M};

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

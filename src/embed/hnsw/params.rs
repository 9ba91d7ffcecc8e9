//! The index's vocabulary: its parameters, its errors, the limits a blob may name, and the
//! constants of the byte format (laid out in [`super::codec`]).

/// The byte format [`Index::to_bytes`] writes and [`Index::from_bytes`] reads; bump it whenever
/// the layout in the module docs changes, and add a line to its version list.
pub const FORMAT_VERSION: u32 = 1;

/// The first bytes of every blob; the trailing `\x1a` stops a blob from passing as text.
pub(super) const MAGIC: [u8; 8] = *b"DXHNSW\0\x1a";

/// Header bytes before the id array (see the layout table).
pub(super) const HEADER_LEN: usize = 41;

/// Bytes of the BLAKE3 hash that closes every blob.
pub(super) const HASH_LEN: usize = 32;

/// The largest vector dimension accepted, so a corrupt header cannot ask for huge rows.
pub const MAX_DIM: usize = 1 << 16;

/// The largest `m`: layer 0 keeps `2m` links and the count is a u16; `hnsw_rs` itself stores `m`
/// as a u8.
pub const MAX_M: usize = 128;

/// Layers `hnsw_rs` allocates (its `NB_LAYER_MAX`); levels run 0..=15.
pub(super) const NB_LAYERS: usize = 16;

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

pub(super) fn corrupt(what: impl Into<String>) -> IndexError {
    IndexError::Corrupt(what.into())
}

pub(super) fn check_params(dim: usize, p: &IndexParams) -> Result<(), IndexError> {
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

//! Jobs over the store: each reads what it needs, calls the algorithms, commits every unit of
//! work in its own transaction, and reports through [`Progress`]. Nothing here prints.

pub mod build;
pub mod check;
pub mod discover;
pub mod embed;
pub mod experiment;
pub mod features;
pub mod import;
pub mod index;
pub mod plan;
pub mod shard;

/// How a job tells its caller what it is doing. The cli turns this into a progress bar on a
/// terminal and silence elsewhere.
pub trait Progress: Sync {
    /// A phase with `total` units of work begins.
    fn start(&self, _what: &str, _total: u64) {}
    /// `n` more units are done.
    fn advance(&self, _n: u64) {}
    /// The phase is over.
    fn finish(&self) {}
}

/// A [`Progress`] that ignores everything.
pub struct Quiet;
impl Progress for Quiet {}

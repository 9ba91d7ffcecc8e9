//! Jobs over the store: each reads what it needs, calls the algorithms, commits every unit of
//! work in its own transaction, and reports through [`Progress`]. Nothing here prints. The
//! command line, the Python package and the web viewer call these jobs and nothing below them.

pub mod build;
pub mod check;
pub mod discover;
pub mod experiment;
pub mod experiment_report;
pub mod import;
pub mod meshfile;
pub mod options;
pub mod plan;
pub mod release;
pub mod remove;
pub mod shard;
pub mod shard_status;
pub mod similar;
pub mod snapshot;
pub mod stage;
pub mod stages;
pub mod stats;
pub mod urdf;

/// How a job tells its caller what it is doing. The cli turns this into a progress bar on a
/// terminal and silence elsewhere.
pub trait Progress: Sync {
    /// A phase with `total` units of work begins.
    fn start(&self, _what: &str, _total: u64) {}
    /// `n` more units are done.
    fn advance(&self, _n: u64) {}
    /// The phase is over.
    fn finish(&self) {}
    /// Whether the user asked to stop (Ctrl-C): long jobs check it between units of work that
    /// commit whole, stop there and report that they stopped.
    fn stopped(&self) -> bool {
        false
    }
}

/// An error and its causes joined with ": ", as the command line prints them (`{:#}`): the one
/// sentence the Python package and the web viewer give too.
pub fn sentence(e: &(dyn std::error::Error + 'static)) -> String {
    let mut s = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        s.push_str(": ");
        s.push_str(&c.to_string());
        cause = c.source();
    }
    s
}

/// A [`Progress`] that ignores everything.
pub struct Quiet;
impl Progress for Quiet {}

//! The command line's JSON answers, built from the same pipeline jobs: `show --json` (what of
//! it concerns the record and its stages), `similar --json` and `plan --json`. Documents, not
//! arrays: the Python side gets the very structure a script parsing the command line's output
//! would.

use std::path::Path;

use dexnet::grasp::antipodal::SamplerParams;
use dexnet::pipeline::plan::{self, PlanRequest, Target};
use dexnet::pipeline::similar::{self, Query};
use dexnet::planner::Policy;
use dexnet::planner::kernel::Bandwidths;
use serde_json::Value;

use crate::errors::{Failure, Kind, OrFail};
use dexnet::pipeline::snapshot::Snapshot as State;

/// `dexnet show KEY --json`, less the ranked grasp list (`grasps` gives every grasp).
pub fn info(s: &State, key: &str) -> Result<Value, Failure> {
    s.document(key).or_fail()
}

/// Exactly one of a key and a mesh file.
fn one_target<'a>(
    key: Option<&'a str>,
    mesh: Option<&'a Path>,
) -> Result<(Option<&'a str>, Option<&'a Path>), Failure> {
    match (key, mesh) {
        (Some(_), Some(_)) | (None, None) => Err(Failure::new(
            Kind::Value,
            "give either a stored object's key or a mesh file, not both",
        )),
        t => Ok(t),
    }
}

/// `dexnet similar --json`.
pub fn similar(
    s: &State,
    key: Option<&str>,
    mesh: Option<&Path>,
    k: usize,
    scanned: bool,
) -> Result<Value, Failure> {
    if k == 0 {
        return Err(Failure::new(Kind::Value, "-k must be at least 1"));
    }
    s.live_only("similar").or_fail()?;
    let query = match one_target(key, mesh)? {
        (Some(key), _) => Query::Key(key),
        (_, Some(path)) => Query::File { path, scanned },
        _ => return Err(Failure::new(Kind::Value, "no query")),
    };
    let res = similar::similar(s.read_tx(), &s.shown, query, k).or_fail()?;
    Ok(res.document())
}

/// `plan`'s settings as Python passes them.
pub struct PlanArgs {
    pub policy: String,
    pub iterations: usize,
    pub neighbors: usize,
    pub seed: u64,
    pub bandwidths: Option<(f64, f64, f64)>,
    pub grasps: Option<usize>,
    /// Ranked grasps to return (None: all).
    pub top: Option<usize>,
}

/// `dexnet plan --json`.
pub fn plan(
    s: &State,
    key: Option<&str>,
    mesh: Option<&Path>,
    scanned: bool,
    a: &PlanArgs,
) -> Result<Value, Failure> {
    let policy: Policy = a
        .policy
        .parse()
        .map_err(|e: dexnet::planner::PlanError| Failure::new(Kind::Value, e.to_string()))?;
    if a.iterations == 0 {
        return Err(Failure::new(Kind::Value, "--iterations must be at least 1"));
    }
    s.live_only("plan").or_fail()?;
    let target = match one_target(key, mesh)? {
        (Some(key), _) => Target::Key(key),
        (_, Some(path)) => Target::File { path, scanned },
        _ => return Err(Failure::new(Kind::Value, "no target")),
    };
    let req = PlanRequest {
        policy,
        iterations: a.iterations,
        neighbors: a.neighbors,
        seed: a.seed,
        bandwidths: a.bandwidths.map(|(g, d, sh)| Bandwidths { grasp: g, gradient: d, shape: sh }),
        grasps: a.grasps.unwrap_or(SamplerParams::default().num_grasps),
    };
    let res = plan::plan(s.read_tx(), &s.shown, target, &req).or_fail()?;
    Ok(plan::document(&res, a.top.unwrap_or(usize::MAX)))
}

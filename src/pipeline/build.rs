//! The build job: every registered stage (`stages::STAGES`) that the options select, over every
//! selected object that lacks a current record, in batches: all per-object stages of one batch
//! of objects run (and commit, one write transaction per object and stage) before the next
//! batch starts, and the stages over the whole dataset (the index) run at the end. Killing a
//! build therefore leaves finished objects whole and loses only the batch in flight; the next
//! build picks up where it stopped. Output does not depend on `--jobs` or the batch size.

use super::Progress;
use super::options::BuildOptions;
use super::stage::{BuildReport, Pass, Shortfalls};
use super::stages::{self, STAGES};
use crate::grasp::antipodal::Reason;
use crate::keys::glob_match;
use crate::store::{Store, StoreError};

/// `meta` key holding the parameters a file's stages were built with ([`stages::build_params`]).
pub const BUILD_PARAMS_KEY: &str = "build_params";

/// Records the build parameters in `store` (only when they changed).
pub fn record_build_params(store: &Store, opts: &BuildOptions) -> Result<(), StoreError> {
    let want = stages::build_params(opts);
    if store.read()?.meta_str(BUILD_PARAMS_KEY)?.as_deref() != Some(want.as_str()) {
        let mut tx = store.write()?;
        tx.set_meta_str(BUILD_PARAMS_KEY, &want)?;
        tx.commit()?;
    }
    Ok(())
}

/// Objects per batch: enough to keep every worker busy in the stages that compute objects in
/// parallel, few enough that an interrupted build loses little.
pub fn batch_size() -> usize {
    2 * rayon::current_num_threads().max(1)
}

/// Runs the selected stages on the ambient rayon pool (the caller sets `--jobs`). Between
/// batches it asks `progress` whether to stop; a stopped build reports `stopped` and what it
/// finished is kept.
pub fn run(
    store: &Store,
    opts: &BuildOptions,
    progress: &dyn Progress,
) -> Result<BuildReport, StoreError> {
    let mut report = BuildReport::default();
    record_build_params(store, opts)?;
    // The objects, from one snapshot, in key order.
    let objects: Vec<(String, [u8; 32])> = {
        let r = store.read()?;
        r.objects()?
            .into_iter()
            .filter(|o| {
                opts.objects.is_empty() || opts.objects.iter().any(|p| glob_match(p, &o.key))
            })
            .map(|o| (o.key, o.content_hash))
            .collect()
    };
    report.unmatched = opts
        .objects
        .iter()
        .filter(|p| !objects.iter().any(|(k, _)| glob_match(p, k)))
        .cloned()
        .collect();
    report.objects = objects.len();
    let mut passes: Vec<Box<dyn Pass + '_>> = Vec::new();
    for stage in STAGES.iter().filter(|s| opts.runs(s.name())) {
        match stage.begin(store, opts) {
            Ok(p) => passes.push(p),
            Err(super::stage::StageError::Store(e)) => return Err(e),
            Err(e) => report.errors.push((stage.name(), e)),
        }
    }
    progress.start("build", objects.len() as u64);
    for batch in objects.chunks(batch_size()) {
        if progress.stopped() {
            report.stopped = true;
            break;
        }
        for pass in passes.iter_mut() {
            pass.batch(store, batch, &mut report)?;
        }
        progress.advance(batch.len() as u64);
    }
    progress.finish();
    // A stopped build adds the counts of its per-object stages so far; the index waits for a
    // finished one.
    let complete = !report.stopped;
    for pass in passes {
        pass.finish(store, complete, &mut report)?;
    }
    if opts.runs("grasps") {
        report.shortfalls = Some(shortfalls(store, &objects, opts.sampler.num_grasps)?);
    }
    Ok(report)
}

/// The grasp shortfalls of `objects`, from their stored grasp sets.
fn shortfalls(
    store: &Store,
    objects: &[(String, [u8; 32])],
    wanted: usize,
) -> Result<Shortfalls, StoreError> {
    let r = store.read()?;
    let mut out = Shortfalls { wanted, ..Shortfalls::default() };
    let mut by_reason: std::collections::BTreeMap<Reason, usize> = Default::default();
    for (key, hash) in objects {
        let Ok(Some(set)) = r.grasps(key) else { continue };
        if set.content_hash != *hash {
            continue;
        }
        out.sampled += 1;
        let n = set.grasps.len();
        let k = set.params.num_grasps as usize;
        if n >= k {
            continue;
        }
        out.short += 1;
        out.none += usize::from(n == 0);
        out.far_short += usize::from(3 * n < 2 * k);
        if let Some(reason) = set.shortfall.as_deref().and_then(Reason::of_shortfall) {
            *by_reason.entry(reason).or_default() += 1;
        }
    }
    out.reasons = by_reason.into_iter().collect();
    out.reasons.sort_by_key(|(r, n)| (std::cmp::Reverse(*n), *r));
    Ok(out)
}

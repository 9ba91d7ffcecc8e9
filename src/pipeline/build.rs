//! The build job: run every registered stage (`stages::STAGES`) that the options select, in
//! order, each over every object that lacks a current record, one write transaction per object
//! and stage. Killing it loses only the work in flight; the next build picks up where it
//! stopped. Output does not depend on `--jobs`.

use super::Progress;
use super::options::BuildOptions;
use super::stage::BuildReport;
use super::stages::{self, STAGES};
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

/// Runs the selected stages on the ambient rayon pool (the caller sets `--jobs`).
pub fn run(
    store: &Store,
    opts: &BuildOptions,
    progress: &dyn Progress,
) -> Result<BuildReport, StoreError> {
    let mut report = BuildReport::default();
    record_build_params(store, opts)?;
    for stage in STAGES.iter().filter(|s| opts.runs(s.name())) {
        stage.run(store, opts, progress, &mut report)?;
    }
    Ok(report)
}

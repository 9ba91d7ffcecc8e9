//! Schema upgrades: one registered step per version pair, each run in one write transaction that
//! reads the old records with their frozen `records::vN` types, writes the new ones, and sets
//! `schema_version` last. An interrupted step leaves the file at the old version.
//!
//! Each step has a note `migrations/NNNN-vA-to-vB.md`; a test matches notes and steps one to one.

use std::path::Path;

use super::{Access, OLDEST_MIGRATABLE, SCHEMA_VERSION, Store, StoreError, meta, tables};

/// One upgrade step from `from` to `from + 1`.
pub struct Step {
    pub from: u32,
    /// The note's file name in `migrations/`.
    pub note: &'static str,
    pub run: fn(&redb::WriteTransaction) -> Result<(), StoreError>,
}

/// Every registered step, oldest first. Schema 1 is the first version, so there is none yet.
pub const STEPS: &[Step] = &[];

/// What `migrate` did.
#[derive(Debug, PartialEq, Eq)]
pub enum Outcome {
    AlreadyCurrent { version: u32 },
    Upgraded { from: u32, to: u32 },
}

/// Upgrades the database at `path` to [`SCHEMA_VERSION`], one transaction per step.
pub fn migrate(path: &Path) -> Result<Outcome, StoreError> {
    let store = Store::open_any_version(path, Access::Write)?;
    let start = store.read()?.meta()?.schema_version;
    if start == SCHEMA_VERSION {
        return Ok(Outcome::AlreadyCurrent { version: start });
    }
    if start > SCHEMA_VERSION {
        return Err(StoreError::TooNew {
            path: path.into(),
            found: start,
            current: SCHEMA_VERSION,
        });
    }
    if start < OLDEST_MIGRATABLE {
        return Err(StoreError::TooOld {
            path: path.into(),
            found: start,
            oldest: OLDEST_MIGRATABLE,
        });
    }
    let mut version = start;
    while version < SCHEMA_VERSION {
        let step = STEPS.iter().find(|s| s.from == version).ok_or_else(|| StoreError::Damaged {
            path: path.into(),
            detail: format!("no migration step registered from version {version}"),
        })?;
        let txn = store.raw_write()?;
        (step.run)(&txn)?;
        {
            let mut m = txn.open_table(tables::META)?;
            let generation = meta::read_u64(&m, meta::GENERATION_KEY)?.unwrap_or(0) + 1;
            meta::write_u64(&mut m, meta::GENERATION_KEY, generation)?;
            meta::write_str(&mut m, meta::TOOL_VERSION_KEY, meta::TOOL_VERSION)?;
            meta::write_u32(&mut m, meta::SCHEMA_VERSION_KEY, version + 1)?;
        }
        txn.commit()?;
        version += 1;
    }
    Ok(Outcome::Upgraded { from: start, to: version })
}

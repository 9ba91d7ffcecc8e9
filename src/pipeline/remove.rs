//! Removing objects (`dexnet rm`): every named object and everything derived from it goes in one
//! transaction, together with the similarity index's refresh, so the index never names a removed
//! object. Releases keep what they froze.

use super::stages::embedding::ModelSource;
use super::stages::index::{IndexStageError, refresh};
use crate::keys::{glob_match, is_glob, suggestion};
use crate::store::{Store, StoreError};

/// Why nothing was removed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RemoveError {
    #[error("no object {} in {db}{hint}; nothing was removed", missing.join(", "))]
    Missing { missing: Vec<String>, db: String, hint: String },
    #[error(transparent)]
    Index(#[from] IndexStageError),
    #[error(transparent)]
    Store(#[from] StoreError),
}

/// Removes the objects `patterns` name (keys, or `*`/`?` globs over keys), all or none: a key
/// or glob that names no object removes nothing, so a typo cannot half-apply. Returns the keys
/// removed, in key order.
pub fn remove(store: &Store, patterns: &[String]) -> Result<Vec<String>, RemoveError> {
    let mut tx = store.write()?;
    let stored: Vec<String> = store.read()?.objects()?.into_iter().map(|o| o.key).collect();
    let mut missing = Vec::new();
    let mut keys = std::collections::BTreeSet::new();
    for p in patterns {
        let matched: Vec<&String> = if is_glob(p) {
            stored.iter().filter(|k| glob_match(p, k)).collect()
        } else {
            stored.iter().filter(|k| *k == p).collect()
        };
        if matched.is_empty() {
            missing.push(p.clone());
        }
        keys.extend(matched.into_iter().cloned());
    }
    if !missing.is_empty() {
        let hint = suggestion(&missing[0], stored.iter().map(String::as_str));
        return Err(RemoveError::Missing { missing, db: store.path().display().to_string(), hint });
    }
    let mut removed = Vec::new();
    for k in keys {
        if tx.remove_object(&k)? {
            removed.push(k);
        }
    }
    if tx.similarity()?.is_some() {
        let model = ModelSource::of_database(&store.read()?)?;
        refresh(&mut tx, &model, false)?;
    }
    tx.commit()?;
    Ok(removed)
}

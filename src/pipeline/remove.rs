//! Removing objects (`dexnet rm`): every named object and everything derived from it goes in one
//! transaction, together with the similarity index's refresh, so the index never names a removed
//! object. Releases keep what they froze.

use super::stages::embedding::ModelSource;
use super::stages::index::{IndexStageError, refresh};
use crate::store::{Store, StoreError};

/// Why nothing was removed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RemoveError {
    #[error("no object {} in {db}; nothing was removed", missing.join(", "))]
    Missing { missing: Vec<String>, db: String },
    #[error(transparent)]
    Index(#[from] IndexStageError),
    #[error(transparent)]
    Store(#[from] StoreError),
}

/// Removes `keys`, all or none: a key that does not exist removes nothing, so a typo cannot
/// half-apply. Returns the keys removed.
pub fn remove(store: &Store, keys: &[String]) -> Result<Vec<String>, RemoveError> {
    let mut tx = store.write()?;
    let mut missing = Vec::new();
    let mut removed = Vec::new();
    for k in keys {
        if tx.remove_object(k)? {
            removed.push(k.clone());
        } else {
            missing.push(k.clone());
        }
    }
    if !missing.is_empty() {
        return Err(RemoveError::Missing { missing, db: store.path().display().to_string() });
    }
    if tx.similarity()?.is_some() {
        let model = ModelSource::of_database(&store.read()?)?;
        refresh(&mut tx, &model, false)?;
    }
    tx.commit()?;
    Ok(removed)
}

//! The database file as the viewer holds it: opened read-only when a request needs it, shared by
//! the requests in flight, and closed as soon as the last of them ends. redb locks a file per
//! process, so an idle viewer must hold nothing: then `dexnet build` can open the file to write
//! it, and the next request sees what the build committed.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use crate::store::{Access, Store, StoreError};

/// Opens and closes the file on demand.
pub struct StoreLease {
    path: PathBuf,
    inner: Mutex<Inner>,
}

struct Inner {
    store: Option<Arc<Store>>,
    users: usize,
}

/// One request's hold on the open store; the file closes when the last hold drops.
pub struct Held<'a> {
    lease: &'a StoreLease,
    store: Option<Arc<Store>>,
}

impl Held<'_> {
    pub fn store(&self) -> Arc<Store> {
        // Always Some until drop.
        self.store.clone().unwrap_or_else(|| unreachable!("a hold owns its store until dropped"))
    }
}

impl StoreLease {
    pub fn new(path: &Path) -> StoreLease {
        StoreLease { path: path.to_path_buf(), inner: Mutex::new(Inner { store: None, users: 0 }) }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The open store, opening it first when no request holds it. A writer between two of its
    /// transactions is waited for briefly (three tries, 50 ms apart); a build that keeps the
    /// file gives [`StoreError::Busy`].
    pub fn acquire(&self) -> Result<Held<'_>, StoreError> {
        let mut g = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        if g.store.is_none() {
            let mut tries = 0;
            let store = loop {
                match Store::open(&self.path, Access::Read) {
                    Err(StoreError::Busy { .. }) if tries < 2 => {
                        tries += 1;
                        std::thread::sleep(Duration::from_millis(50));
                    }
                    r => break r?,
                }
            };
            g.store = Some(Arc::new(store));
        }
        g.users += 1;
        Ok(Held { lease: self, store: g.store.clone() })
    }

    /// Whether the file is open now (for tests: an idle viewer holds nothing).
    pub fn is_open(&self) -> bool {
        self.inner.lock().unwrap_or_else(PoisonError::into_inner).store.is_some()
    }
}

impl Drop for Held<'_> {
    fn drop(&mut self) {
        let mine = self.store.take();
        let mut g = self.lease.inner.lock().unwrap_or_else(PoisonError::into_inner);
        drop(mine);
        g.users = g.users.saturating_sub(1);
        if g.users == 0 {
            // The last hold: close the file while no other request can begin opening it.
            g.store = None;
        }
    }
}

//! The database: one redb file, its schema version, and typed read and write transactions.
//!
//! Every write goes through [`WriteTx`], which advances the dataset generation in the same
//! transaction as the data, so a committed generation names exactly one state of the dataset.
//! Reads go through [`ReadTx`], which validates every record it hands out.

mod approaches;
pub mod meta;
pub mod migrate;
pub mod tables;

use std::path::{Path, PathBuf};

use redb::{ReadableDatabase, ReadableTable, ReadableTableMetadata};

use crate::mesh::TriMesh;
use crate::records::{self, RecordError, v1, v2};

/// The schema version this build reads and writes.
///
/// Version history (each step has a note in `migrations/` and code in `store::migrate`):
/// - 1 (dexnet 0.1.0): `meta`, `objects`, `meshes`, `sdf`, `grasps`, ... (`schema/v1.md`).
/// - 2: compact `sdf` and `features` records, the `summaries` table, releases that name their
///   grid layout (`schema/v2.md`, `migrations/0001-v1-to-v2.md`).
pub const SCHEMA_VERSION: u32 = 2;

/// The oldest schema version `dexnet migrate` can upgrade from.
pub const OLDEST_MIGRATABLE: u32 = 1;

/// The page cache of an open database.
pub const CACHE_BYTES: usize = 128 << 20;

/// Upper bound on one decompressed mesh record (a 10-million-face mesh is about 600 MB).
pub const MAX_MESH_BYTES: usize = 4 << 30;

/// Every record of a table by key, each read on its own: one corrupt record is an error beside
/// its key, not the end of the listing.
pub type Listing<T> = Vec<(String, Result<T, StoreError>)>;

/// Why the database could not be opened, read or written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum StoreError {
    #[error("no database at {path}: run `dexnet init` to create one")]
    Missing { path: PathBuf },
    #[error("{path} already exists: remove it or choose another --db path")]
    AlreadyExists { path: PathBuf },
    #[error(
        "database {path} is busy: another dexnet process is writing it; try again when it finishes"
    )]
    Busy { path: PathBuf },
    #[error("{path} is not a dexnet database ({detail})")]
    NotADatabase { path: PathBuf, detail: String },
    #[error("database {path} is damaged ({detail}); run `dexnet check` for details")]
    Damaged { path: PathBuf, detail: String },
    #[error(
        "database {path} has schema version {found}, this dexnet uses {current}: run `dexnet migrate` to upgrade it"
    )]
    UpgradeRequired { path: PathBuf, found: u32, current: u32 },
    #[error(
        "database {path} has schema version {found}, older than this dexnet can migrate (oldest {oldest}): run `dexnet migrate` with an older dexnet release first"
    )]
    TooOld { path: PathBuf, found: u32, oldest: u32 },
    #[error(
        "database {path} has schema version {found}, newer than this dexnet understands ({current}): use a newer dexnet"
    )]
    TooNew { path: PathBuf, found: u32, current: u32 },
    #[error("release {name} already exists in {path}; releases never change, pick another name")]
    ReleaseExists { path: PathBuf, name: String },
    #[error("release name {name:?} must be non-empty, without '/' or control characters")]
    BadReleaseName { name: String },
    #[error("no object {key:?} in {path}{hint}; `dexnet ls` lists the keys")]
    NoObject { key: String, path: PathBuf, hint: String },
    #[error("record {key:?} in table {table} is corrupt: {reason}")]
    Corrupt { table: &'static str, key: String, reason: String },
    #[error("{0}")]
    DiskFull(#[source] DiskFull),
    #[error("database error: {0}")]
    Db(#[from] redb::Error),
}

/// The disk holding a database filled up while it was written. Redb's commit is copy-on-write
/// with a two-phase header, so the file keeps its last committed state; the handle that failed
/// refuses every later operation, so the command stops here. Its own error type (rather than
/// fields of [`StoreError::DiskFull`]) so the cli finds it in an error's chain through the
/// transparent wrappers of the pipeline's errors.
#[derive(Debug, thiserror::Error)]
#[error(
    "the disk holding {path} is full; nothing committed is lost: free some space, then run the same command again and it resumes where it stopped"
)]
pub struct DiskFull {
    pub path: PathBuf,
    #[source]
    pub source: std::io::Error,
}

/// Whether an I/O error says the file system has no room left: ENOSPC (`StorageFull`) or the
/// user's quota used up (EDQUOT, `QuotaExceeded`); std maps both from the raw OS codes on every
/// platform.
pub fn is_disk_full(e: &std::io::Error) -> bool {
    matches!(e.kind(), std::io::ErrorKind::StorageFull | std::io::ErrorKind::QuotaExceeded)
}

impl StoreError {
    pub(crate) fn corrupt(table: &'static str, key: &str, reason: impl ToString) -> Self {
        StoreError::Corrupt { table, key: key.to_string(), reason: reason.to_string() }
    }

    /// This error, as [`StoreError::DiskFull`] naming `path` when redb failed for want of room.
    /// Redb's errors carry no file name, so every write path of this module passes its own.
    pub(crate) fn in_file(self, path: &Path) -> StoreError {
        match self {
            StoreError::Db(redb::Error::Io(source)) if is_disk_full(&source) => {
                StoreError::DiskFull(DiskFull { path: path.to_path_buf(), source })
            }
            other => other,
        }
    }
}

macro_rules! from_redb {
    ($($t:ty),*) => {$(
        impl From<$t> for StoreError {
            fn from(e: $t) -> Self {
                StoreError::Db(e.into())
            }
        }
    )*};
}
from_redb!(redb::TransactionError, redb::TableError, redb::StorageError, redb::CommitError);

/// Whether a command writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Access {
    /// Read-only: may run beside a writer in another process and sees its committed snapshots.
    Read,
    Write,
}

enum Handle {
    Rw(redb::Database),
    Ro(redb::ReadOnlyDatabase),
}

/// An open database file whose schema version matches this build.
pub struct Store {
    handle: Handle,
    path: PathBuf,
}

/// What `ls` shows of an object besides its record: see [`ReadTx::summary`].
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectSummary {
    pub stages: Vec<&'static str>,
    /// Grasps sampled, once the grasps stage ran.
    pub grasps: Option<usize>,
    /// The highest P_F among them, once labelled (`None` with no grasp).
    pub best_pf: Option<f64>,
}

impl ObjectSummary {
    /// What a stored summary record says.
    pub fn of(rec: &v2::SummaryRecord) -> ObjectSummary {
        ObjectSummary {
            stages: rec.stage_names(),
            grasps: rec.has("grasps").then_some(rec.grasps as usize),
            best_pf: rec.pf.iter().copied().reduce(f64::max),
        }
    }
}

/// Metadata read from the `meta` table.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MetaInfo {
    pub schema_version: u32,
    pub generation: u64,
    pub tool_version: String,
    pub created_by: String,
}

fn builder() -> redb::Builder {
    // Single-writer mode: one process writes while any number of others open the file read-only
    // and follow its commits, so `ls`, `show`, `similar`, `export` and `check` answer during an
    // hours-long build. A second writer is refused at once (reported as "busy"). The mode allows
    // no non-durable commits, so every commit is fsynced: 0.3 ms here, against milliseconds to
    // seconds of work per committed object (README, "Watching a build").
    let mut b = redb::Database::builder();
    b.set_concurrency_mode(redb::ConcurrencyMode::SingleWriter);
    // Redb's default page cache is 1 GiB; jobs stream objects one at a time, so a smaller cache
    // keeps peak memory bounded without slowing them.
    b.set_cache_size(CACHE_BYTES);
    b
}

/// Files up to this size have every page checksum verified on open, so a damaged small file is
/// reported cleanly before any read; larger files are verified by `dexnet check`, and damage met
/// while reading them is a record that fails validation or a redb panic the cli reports as
/// damage. The check reads the whole file (about 1 ms per MiB here: 23 ms for a 20 MiB file of
/// 10,000 objects), so the bound keeps every open well under 100 ms; at the former 64 MiB it
/// took about 75 ms.
pub const VERIFY_ON_OPEN_BYTES: u64 = 16 << 20;

fn checked_builder(path: &Path) -> redb::Builder {
    let mut b = builder();
    if std::fs::metadata(path).is_ok_and(|m| m.len() <= VERIFY_ON_OPEN_BYTES) {
        b.set_check_integrity_on_open(true);
    }
    b
}

impl Store {
    /// Creates a new, empty database at `path`; fails if anything is already there.
    pub fn create(path: &Path) -> Result<Store, StoreError> {
        Self::create_empty(path).map_err(|e| e.in_file(path))
    }

    fn create_empty(path: &Path) -> Result<Store, StoreError> {
        if path.exists() {
            return Err(StoreError::AlreadyExists { path: path.to_path_buf() });
        }
        let db = builder().create(path).map_err(|e| map_open_error(path, e))?;
        let store = Store { handle: Handle::Rw(db), path: path.to_path_buf() };
        let txn = store.rw()?.begin_write()?;
        {
            let mut m = txn.open_table(tables::META)?;
            meta::write_u32(&mut m, meta::SCHEMA_VERSION_KEY, SCHEMA_VERSION)?;
            meta::write_u64(&mut m, meta::GENERATION_KEY, 1)?;
            meta::write_str(&mut m, meta::TOOL_VERSION_KEY, meta::TOOL_VERSION)?;
            meta::write_str(&mut m, meta::CREATED_BY_KEY, meta::TOOL_VERSION)?;
        }
        txn.open_table(tables::OBJECTS)?;
        txn.open_table(tables::MESHES)?;
        txn.open_table(tables::SDFS)?;
        txn.open_table(tables::GRASPS)?;
        txn.open_table(tables::FEATURES)?;
        txn.open_table(tables::SUMMARIES)?;
        txn.open_table(tables::RELEASES)?;
        txn.open_table(tables::BLOBS)?;
        txn.commit()?;
        Ok(store)
    }

    /// Opens an existing database whose schema version is this build's.
    pub fn open(path: &Path, access: Access) -> Result<Store, StoreError> {
        let store = Self::open_any_version(path, access)?;
        let found = store.read()?.meta()?.schema_version;
        match found {
            v if v == SCHEMA_VERSION => Ok(store),
            v if v > SCHEMA_VERSION => {
                Err(StoreError::TooNew { path: path.into(), found: v, current: SCHEMA_VERSION })
            }
            v if v >= OLDEST_MIGRATABLE => Err(StoreError::UpgradeRequired {
                path: path.into(),
                found: v,
                current: SCHEMA_VERSION,
            }),
            v => Err(StoreError::TooOld { path: path.into(), found: v, oldest: OLDEST_MIGRATABLE }),
        }
    }

    /// Opens a database of any schema version (for `migrate` and `check`).
    pub fn open_any_version(path: &Path, access: Access) -> Result<Store, StoreError> {
        // Redb trusts the file on a plain open and can panic on a damaged one (its docs say so;
        // a full integrity check on every open would read the whole file). A panic here can only
        // come from the file's bytes, so it is reported as damage.
        match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            Self::open_unchecked(path, access)
        })) {
            Ok(r) => r,
            Err(panic) => {
                Err(StoreError::Damaged { path: path.into(), detail: panic_message(&*panic) })
            }
        }
    }

    fn open_unchecked(path: &Path, access: Access) -> Result<Store, StoreError> {
        if !path.exists() {
            return Err(StoreError::Missing { path: path.to_path_buf() });
        }
        if path.is_dir() {
            return Err(StoreError::NotADatabase {
                path: path.into(),
                detail: "it is a directory".into(),
            });
        }
        let handle = match access {
            Access::Write => {
                Handle::Rw(checked_builder(path).open(path).map_err(|e| map_open_error(path, e))?)
            }
            Access::Read => match checked_builder(path).open_read_only(path) {
                Ok(db) => Handle::Ro(db),
                // A file left by a killed writer needs the repair a writable open performs.
                Err(redb::DatabaseError::RepairAborted)
                | Err(redb::DatabaseError::Storage(redb::StorageError::Corrupted(_))) => {
                    Handle::Rw(
                        checked_builder(path).open(path).map_err(|e| map_open_error(path, e))?,
                    )
                }
                Err(e) => return Err(map_open_error(path, e)),
            },
        };
        Self::from_handle(path, handle)
    }

    fn from_handle(path: &Path, handle: Handle) -> Result<Store, StoreError> {
        let store = Store { handle, path: path.to_path_buf() };
        // A redb file without our meta table is some other program's database.
        let txn = store.begin_read()?;
        match txn.open_table(tables::META) {
            Ok(_) => {}
            Err(redb::TableError::TableDoesNotExist(_)) => {
                return Err(StoreError::NotADatabase {
                    path: path.into(),
                    detail: "no dexnet metadata".into(),
                });
            }
            Err(e) => return Err(StoreError::Damaged { path: path.into(), detail: e.to_string() }),
        }
        Ok(store)
    }

    /// Opens read-only after redb has verified the checksum of every page (slow on big files;
    /// `check` uses it), falling back to a repairing writable open for a file left by a crash.
    pub fn open_verified(path: &Path) -> Result<Store, StoreError> {
        match std::panic::catch_unwind(|| Self::open_verified_unchecked(path)) {
            Ok(r) => r,
            Err(panic) => {
                Err(StoreError::Damaged { path: path.into(), detail: panic_message(&*panic) })
            }
        }
    }

    fn open_verified_unchecked(path: &Path) -> Result<Store, StoreError> {
        if !path.exists() {
            return Err(StoreError::Missing { path: path.to_path_buf() });
        }
        let mut b = builder();
        b.set_check_integrity_on_open(true);
        let handle = match b.open_read_only(path) {
            Ok(db) => Handle::Ro(db),
            Err(redb::DatabaseError::RepairAborted) => {
                Handle::Rw(b.open(path).map_err(|e| map_open_error(path, e))?)
            }
            Err(redb::DatabaseError::Storage(redb::StorageError::Corrupted(c))) => {
                return Err(StoreError::Damaged { path: path.into(), detail: c.to_string() });
            }
            Err(e) => return Err(map_open_error(path, e)),
        };
        Self::from_handle(path, handle)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    fn rw(&self) -> Result<&redb::Database, StoreError> {
        match &self.handle {
            Handle::Rw(db) => Ok(db),
            Handle::Ro(_) => Err(StoreError::Db(redb::Error::Io(std::io::Error::other(
                "database was opened read-only",
            )))),
        }
    }

    fn begin_read(&self) -> Result<redb::ReadTransaction, StoreError> {
        Ok(match &self.handle {
            Handle::Rw(db) => db.begin_read()?,
            Handle::Ro(db) => db.begin_read()?,
        })
    }

    /// A consistent snapshot of the whole database.
    pub fn read(&self) -> Result<ReadTx, StoreError> {
        Ok(ReadTx { txn: self.begin_read()?, path: self.path.clone() })
    }

    /// A write transaction; its commit advances the generation and is durable.
    pub fn write(&self) -> Result<WriteTx<'_>, StoreError> {
        let begin = || -> Result<WriteTx<'_>, StoreError> {
            let txn = self.rw()?.begin_write()?;
            let generation = {
                let m = txn.open_table(tables::META)?;
                meta::read_u64(&m, meta::GENERATION_KEY)?.unwrap_or(0) + 1
            };
            Ok(WriteTx { txn, generation, store: self })
        };
        begin().map_err(|e| e.in_file(&self.path))
    }

    /// Rewrites the file so the pages freed by removals and rebuilds go back to the file system.
    /// Readers in other processes may stay open; it waits for none.
    pub fn compact(&mut self) -> Result<(), StoreError> {
        let Handle::Rw(db) = &mut self.handle else {
            return Err(StoreError::Db(redb::Error::Io(std::io::Error::other(
                "database was opened read-only",
            ))));
        };
        db.compact(redb::CompactionMode::Balanced)
            .map_err(|e| StoreError::Db(e.into()).in_file(&self.path))?;
        Ok(())
    }

    /// The raw redb transaction, for migrations that read tables of older versions.
    pub(crate) fn raw_write(&self) -> Result<redb::WriteTransaction, StoreError> {
        Ok(self.rw()?.begin_write()?)
    }
}

/// The text of a caught panic.
pub fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unreadable state".into())
}

fn map_open_error(path: &Path, e: redb::DatabaseError) -> StoreError {
    match e {
        redb::DatabaseError::DatabaseAlreadyOpen | redb::DatabaseError::LockProtocolMismatch => {
            StoreError::Busy { path: path.into() }
        }
        redb::DatabaseError::UpgradeRequired(v) => StoreError::NotADatabase {
            path: path.into(),
            detail: format!("redb file format {v} is too old"),
        },
        // Opening writes: a file left by a failed writer is repaired, a new one gets its header.
        redb::DatabaseError::Storage(redb::StorageError::Io(io)) if is_disk_full(&io) => {
            StoreError::DiskFull(DiskFull { path: path.into(), source: io })
        }
        redb::DatabaseError::Storage(redb::StorageError::Io(io))
            if io.kind() == std::io::ErrorKind::PermissionDenied =>
        {
            StoreError::Damaged { path: path.into(), detail: format!("cannot open it: {io}") }
        }
        // Redb reports a foreign file as a corrupted header; anything else is a damaged database.
        redb::DatabaseError::Storage(s) if s.to_string().contains("magic") => {
            StoreError::NotADatabase { path: path.into(), detail: "it has no redb header".into() }
        }
        redb::DatabaseError::Storage(s) => {
            StoreError::Damaged { path: path.into(), detail: s.to_string() }
        }
        other => StoreError::Damaged { path: path.into(), detail: other.to_string() },
    }
}

/// A read snapshot.
pub struct ReadTx {
    txn: redb::ReadTransaction,
    path: PathBuf,
}

impl ReadTx {
    pub fn meta(&self) -> Result<MetaInfo, StoreError> {
        let m = self.txn.open_table(tables::META)?;
        let schema_version = meta::read_u32(&m, meta::SCHEMA_VERSION_KEY)?
            .ok_or_else(|| StoreError::corrupt("meta", meta::SCHEMA_VERSION_KEY, "missing"))?;
        Ok(MetaInfo {
            schema_version,
            generation: meta::read_u64(&m, meta::GENERATION_KEY)?.unwrap_or(0),
            tool_version: meta::read_string(&m, meta::TOOL_VERSION_KEY)?.unwrap_or_default(),
            created_by: meta::read_string(&m, meta::CREATED_BY_KEY)?.unwrap_or_default(),
        })
    }

    /// A string from the `meta` table (e.g. `build_params`).
    pub fn meta_str(&self, key: &str) -> Result<Option<String>, StoreError> {
        let m = self.txn.open_table(tables::META)?;
        meta::read_string(&m, key)
    }

    /// The stored bytes of everything one object has, per table, for copying between files
    /// (shards, merges). Every record is validated before it is handed out.
    pub fn object_bytes(&self, key: &str) -> Result<Option<ObjectBytes>, StoreError> {
        let t = self.txn.open_table(tables::OBJECTS)?;
        let Some(v) = t.get(key)? else { return Ok(None) };
        let record = decode_object(key, v.value())?;
        let mesh = match self.txn.open_table(tables::MESHES)?.get(key)? {
            Some(m) => m.value().to_vec(),
            None => return Err(StoreError::corrupt("meshes", key, "the object has no mesh")),
        };
        self.mesh(key)?;
        let sdf = match self.sdfs()?.get(key)? {
            Some(g) => {
                g.record()?;
                Some(SdfBytes { layout: 2, bytes: g.guard.value().to_vec() })
            }
            None => None,
        };
        let grasps = match open_optional(&self.txn, tables::GRASPS)? {
            Some(t) => match t.get(key)? {
                Some(g) => {
                    self.grasps(key)?;
                    Some(g.value().to_vec())
                }
                None => None,
            },
            None => None,
        };
        let features = match open_optional(&self.txn, tables::FEATURES)? {
            Some(t) => match t.get(key)? {
                Some(v) => {
                    decode_features(key, v.value())?;
                    Some(v.value().to_vec())
                }
                None => None,
            },
            None => None,
        };
        let embedding = match open_optional(&self.txn, tables::EMBEDDINGS)? {
            Some(t) => match t.get(key)? {
                Some(v) => {
                    self.embedding(key)?;
                    Some(v.value().to_vec())
                }
                None => None,
            },
            None => None,
        };
        let approaches = self.approach_bytes(key)?;
        Ok(Some(ObjectBytes { record, mesh, sdf, grasps, features, approaches, embedding }))
    }

    /// One object's record, validated.
    pub fn object(&self, key: &str) -> Result<Option<v1::ObjectRecord>, StoreError> {
        let t = self.txn.open_table(tables::OBJECTS)?;
        let Some(v) = t.get(key)? else { return Ok(None) };
        decode_object(key, v.value()).map(Some)
    }

    /// The object `key`, or [`StoreError::NoObject`] with the nearest stored keys as a "did you
    /// mean".
    pub fn require_object(&self, key: &str) -> Result<v1::ObjectRecord, StoreError> {
        if let Some(o) = self.object(key)? {
            return Ok(o);
        }
        Err(self.no_object(key)?)
    }

    /// The error for a key that is not stored, with its "did you mean".
    pub fn no_object(&self, key: &str) -> Result<StoreError, StoreError> {
        let t = self.txn.open_table(tables::OBJECTS)?;
        let mut keys = Vec::new();
        for e in t.iter()? {
            keys.push(e?.0.value().to_string());
        }
        let hint = crate::keys::suggestion(key, keys.iter().map(String::as_str));
        Ok(StoreError::NoObject { key: key.to_string(), path: self.path.clone(), hint })
    }

    pub fn object_count(&self) -> Result<u64, StoreError> {
        Ok(self.txn.open_table(tables::OBJECTS)?.len()?)
    }

    /// Every object record in key order. A record that fails validation is an error naming it.
    pub fn objects(&self) -> Result<Vec<v1::ObjectRecord>, StoreError> {
        let t = self.txn.open_table(tables::OBJECTS)?;
        let mut out = Vec::with_capacity(t.len()? as usize);
        for item in t.iter()? {
            let (k, v) = item?;
            out.push(decode_object(k.value(), v.value())?);
        }
        Ok(out)
    }

    /// Every object key, with its record's validation result (for `check`).
    pub fn objects_checked(&self) -> Result<Listing<v1::ObjectRecord>, StoreError> {
        let t = self.txn.open_table(tables::OBJECTS)?;
        let mut out = Vec::new();
        for item in t.iter()? {
            let (k, v) = item?;
            out.push((k.value().to_string(), decode_object(k.value(), v.value())));
        }
        Ok(out)
    }

    /// Keys present in the `meshes` table.
    pub fn mesh_keys(&self) -> Result<Vec<String>, StoreError> {
        let t = self.txn.open_table(tables::MESHES)?;
        let mut out = Vec::new();
        for item in t.iter()? {
            out.push(item?.0.value().to_string());
        }
        Ok(out)
    }

    /// One object's preprocessed mesh.
    pub fn mesh(&self, key: &str) -> Result<Option<TriMesh>, StoreError> {
        let t = self.txn.open_table(tables::MESHES)?;
        let Some(v) = t.get(key)? else { return Ok(None) };
        v1::MeshRecord::decode(v.value(), MAX_MESH_BYTES)
            .and_then(v1::MeshRecord::into_mesh)
            .map(Some)
            .map_err(|e| StoreError::corrupt("meshes", key, e))
    }

    /// Bytes each table takes in the file (its stored entries, the tree pages above them and
    /// their unused room), in `tables::ALL` order; a table not created yet takes 0. Reads every
    /// page of the file.
    pub fn table_bytes(&self) -> Result<Vec<(&'static str, u64)>, StoreError> {
        self.table_bytes_except(&[])
    }

    /// [`ReadTx::table_bytes`] with the tables named in `skip` left out (reported as 0), so a
    /// caller that knows their sizes another way does not read their pages.
    pub fn table_bytes_except(
        &self,
        skip: &[&str],
    ) -> Result<Vec<(&'static str, u64)>, StoreError> {
        fn one<K: redb::Key + 'static, V: redb::Value + 'static>(
            txn: &redb::ReadTransaction,
            def: redb::TableDefinition<K, V>,
            skip: &[&str],
        ) -> Result<u64, StoreError> {
            use redb::TableHandle;
            if skip.contains(&def.name()) {
                return Ok(0);
            }
            Ok(match open_optional(txn, def)? {
                Some(t) => {
                    let s = t.stats()?;
                    s.stored_bytes() + s.metadata_bytes() + s.fragmented_bytes()
                }
                None => 0,
            })
        }
        let t = &self.txn;
        Ok(vec![
            ("meta", one(t, tables::META, skip)?),
            ("objects", one(t, tables::OBJECTS, skip)?),
            ("meshes", one(t, tables::MESHES, skip)?),
            ("sdf", one(t, tables::SDFS, skip)?),
            ("grasps", one(t, tables::GRASPS, skip)?),
            ("features", one(t, tables::FEATURES, skip)?),
            ("summaries", one(t, tables::SUMMARIES, skip)?),
            ("approaches", one(t, tables::APPROACHES, skip)?),
            ("embeddings", one(t, tables::EMBEDDINGS, skip)?),
            ("similarity", one(t, tables::SIMILARITY, skip)?),
            ("models", one(t, tables::MODELS, skip)?),
            ("releases", one(t, tables::RELEASES, skip)?),
            ("blobs", one(t, tables::BLOBS, skip)?),
        ])
    }

    /// The stages an object has, its grasp count and its best P_F, read in place (`ls` asks
    /// this for every object, so no grasp is copied).
    pub fn summary(&self, key: &str) -> Result<ObjectSummary, StoreError> {
        Ok(ObjectSummary::of(&self.summary_record(key)?.unwrap_or_default()))
    }

    /// The stages this object has completed, in pipeline order.
    pub fn stages(&self, key: &str) -> Result<Vec<&'static str>, StoreError> {
        Ok(self.summary(key)?.stages)
    }

    /// The stored summary of `key` (`None` for a key with no object).
    pub fn summary_record(&self, key: &str) -> Result<Option<v2::SummaryRecord>, StoreError> {
        let Some(t) = open_optional(&self.txn, tables::SUMMARIES)? else { return Ok(None) };
        let Some(v) = t.get(key)? else { return Ok(None) };
        records::from_bytes(v.value())
            .map(Some)
            .map_err(|e| StoreError::corrupt("summaries", key, e))
    }

    /// Every stored summary, in key order: one pass over the table, for the questions asked of
    /// every object at once (`stats`), where a lookup per key costs a tree descent each.
    pub fn summary_records(&self) -> Result<Vec<(String, v2::SummaryRecord)>, StoreError> {
        let Some(t) = open_optional(&self.txn, tables::SUMMARIES)? else { return Ok(Vec::new()) };
        let mut out = Vec::with_capacity(t.len()? as usize);
        for item in t.iter()? {
            let (k, v) = item?;
            let key = k.value();
            let rec = records::from_bytes(v.value())
                .map_err(|e| StoreError::corrupt("summaries", key, e))?;
            out.push((key.to_string(), rec));
        }
        Ok(out)
    }

    /// The summary `key`'s stored records call for, read from the records themselves (what
    /// `check` compares the stored summary with).
    pub fn summary_from_records(&self, key: &str) -> Result<v2::SummaryRecord, StoreError> {
        let mut rec = v2::SummaryRecord::default();
        rec.set_record("mesh", value_len(Some(self.txn.open_table(tables::MESHES)?), key)?);
        rec.set_record("sdf", value_len(open_optional(&self.txn, tables::SDFS)?, key)?);
        rec.set_grasps(self.grasps(key)?.as_ref());
        rec.set_bytes(
            "grasps",
            value_len(open_optional(&self.txn, tables::GRASPS)?, key)?.unwrap_or(0),
        );
        rec.set_record("features", value_len(open_optional(&self.txn, tables::FEATURES)?, key)?);
        rec.set_record(
            "approaches",
            value_len(open_optional(&self.txn, tables::APPROACHES)?, key)?,
        );
        let e = self.embedding(key)?;
        rec.set_record("embedding", value_len(open_optional(&self.txn, tables::EMBEDDINGS)?, key)?);
        rec.set("index", e.is_some_and(|e| e.pca_id.is_some()));
        Ok(rec)
    }

    /// One object's grasp set, validated and copied out.
    pub fn grasps(&self, key: &str) -> Result<Option<v1::GraspSetRecord>, StoreError> {
        let Some(t) = open_optional(&self.txn, tables::GRASPS)? else { return Ok(None) };
        let Some(v) = t.get(key)? else { return Ok(None) };
        records::from_bytes(v.value()).map(Some).map_err(|e| StoreError::corrupt("grasps", key, e))
    }

    /// Keys present in the `grasps` table.
    pub fn grasp_keys(&self) -> Result<Vec<String>, StoreError> {
        let Some(t) = open_optional(&self.txn, tables::GRASPS)? else { return Ok(Vec::new()) };
        let mut out = Vec::new();
        for item in t.iter()? {
            out.push(item?.0.value().to_string());
        }
        Ok(out)
    }

    /// One object's grasp features, validated and copied out.
    pub fn features(&self, key: &str) -> Result<Option<v1::FeatureSetRecord>, StoreError> {
        let Some(t) = open_optional(&self.txn, tables::FEATURES)? else { return Ok(None) };
        let Some(v) = t.get(key)? else { return Ok(None) };
        decode_features(key, v.value()).map(Some)
    }

    /// The header of one object's feature set (parameters and hashes) without decoding the
    /// values.
    pub fn features_header(&self, key: &str) -> Result<Option<FeaturesHeader>, StoreError> {
        let Some(t) = open_optional(&self.txn, tables::FEATURES)? else { return Ok(None) };
        let Some(v) = t.get(key)? else { return Ok(None) };
        let rec: &v2::ArchivedFeatureSetRecord =
            records::access(v.value()).map_err(|e| StoreError::corrupt("features", key, e))?;
        let params: v1::FeatureParamsRecord =
            rkyv::deserialize::<_, rkyv::rancor::Error>(&rec.params)
                .map_err(|e| StoreError::corrupt("features", key, e))?;
        Ok(Some(FeaturesHeader {
            params,
            content_hash: rec.content_hash,
            grasps_hash: rec.grasps_hash,
        }))
    }

    /// Keys present in the `features` table.
    pub fn feature_keys(&self) -> Result<Vec<String>, StoreError> {
        keys_of(open_optional(&self.txn, tables::FEATURES)?)
    }

    /// One object's embedding record.
    pub fn embedding(&self, key: &str) -> Result<Option<v1::EmbeddingRecord>, StoreError> {
        let Some(t) = open_optional(&self.txn, tables::EMBEDDINGS)? else { return Ok(None) };
        let Some(v) = t.get(key)? else { return Ok(None) };
        records::from_bytes(v.value())
            .map(Some)
            .map_err(|e| StoreError::corrupt("embeddings", key, e))
    }

    /// Every embedding record, in key order, each validated on its own.
    pub fn embeddings(&self) -> Result<Listing<v1::EmbeddingRecord>, StoreError> {
        match open_optional(&self.txn, tables::EMBEDDINGS)? {
            Some(t) => embeddings_in(&t),
            None => Ok(Vec::new()),
        }
    }

    /// The model id of the first embedding record in key order, if any (one record read, so
    /// cheap on any database).
    pub fn first_embedding_model(&self) -> Result<Option<String>, StoreError> {
        let Some(t) = open_optional(&self.txn, tables::EMBEDDINGS)? else { return Ok(None) };
        let Some((k, v)) = t.first()? else { return Ok(None) };
        let rec: v1::EmbeddingRecord = records::from_bytes(v.value())
            .map_err(|e| StoreError::corrupt("embeddings", k.value(), e))?;
        Ok(Some(rec.model_id))
    }

    /// The dataset's similarity index (PCA and HNSW), if built.
    pub fn similarity(&self) -> Result<Option<v1::SimilarityIndexRecord>, StoreError> {
        let Some(t) = open_optional(&self.txn, tables::SIMILARITY)? else { return Ok(None) };
        let Some(v) = t.get(tables::SIMILARITY_KEY)? else { return Ok(None) };
        records::from_bytes(v.value())
            .map(Some)
            .map_err(|e| StoreError::corrupt("similarity", tables::SIMILARITY_KEY, e))
    }

    /// A stored CNN model file, by id.
    pub fn model(&self, id: &str) -> Result<Option<v1::ModelRecord>, StoreError> {
        let Some(t) = open_optional(&self.txn, tables::MODELS)? else { return Ok(None) };
        let Some(v) = t.get(id)? else { return Ok(None) };
        records::from_bytes(v.value()).map(Some).map_err(|e| StoreError::corrupt("models", id, e))
    }

    /// A content digest of every record (BLAKE3, hex), independent of when and in how many
    /// transactions, processes or shards the records were written: object records are hashed
    /// with their `generation` zeroed, and `meta` is left out.
    pub fn digest(&self) -> Result<String, StoreError> {
        let mut h = blake3::Hasher::new();
        h.update(b"dexnet digest v1\0");
        let mut feed = |table: &str, key: &str, value: &[u8]| {
            for part in [table.as_bytes(), key.as_bytes(), value] {
                h.update(&(part.len() as u64).to_le_bytes());
                h.update(part);
            }
        };
        for item in self.txn.open_table(tables::OBJECTS)?.iter()? {
            let (k, v) = item?;
            let mut rec = decode_object(k.value(), v.value())?;
            rec.generation = 0;
            feed("objects", k.value(), &records::to_bytes(&rec));
        }
        for item in self.txn.open_table(tables::MESHES)?.iter()? {
            let (k, v) = item?;
            feed("meshes", k.value(), v.value());
        }
        if let Some(t) = open_optional(&self.txn, tables::SDFS)? {
            for item in t.iter()? {
                let (k, v) = item?;
                feed("sdf", k.value(), v.value());
            }
        }
        if let Some(t) = open_optional(&self.txn, tables::GRASPS)? {
            for item in t.iter()? {
                let (k, v) = item?;
                feed("grasps", k.value(), v.value());
            }
        }
        if let Some(t) = open_optional(&self.txn, tables::FEATURES)? {
            for item in t.iter()? {
                let (k, v) = item?;
                feed("features", k.value(), v.value());
            }
        }
        if let Some(t) = open_optional(&self.txn, tables::APPROACHES)? {
            for item in t.iter()? {
                let (k, v) = item?;
                feed("approaches", k.value(), v.value());
            }
        }
        if let Some(t) = open_optional(&self.txn, tables::EMBEDDINGS)? {
            for item in t.iter()? {
                let (k, v) = item?;
                feed("embeddings", k.value(), v.value());
            }
        }
        // The PCA and the key list, not the HNSW graph: parallel insertion makes the graph's
        // links depend on timing, while what it answers is fixed by the embeddings.
        if let Some(mut s) = self.similarity()? {
            s.hnsw.clear();
            feed("similarity", tables::SIMILARITY_KEY, &records::to_bytes(&s));
        }
        if let Some(t) = open_optional(&self.txn, tables::MODELS)? {
            for item in t.iter()? {
                let (k, v) = item?;
                feed("models", k.value(), v.value());
            }
        }
        Ok(h.finalize().to_hex().to_string())
    }

    /// Every release, by name.
    pub fn releases(&self) -> Result<Vec<v2::ReleaseRecord>, StoreError> {
        let Some(t) = open_optional(&self.txn, tables::RELEASES)? else { return Ok(Vec::new()) };
        let mut out = Vec::new();
        for item in t.iter()? {
            let (k, v) = item?;
            out.push(
                records::from_bytes(v.value())
                    .map_err(|e| StoreError::corrupt("releases", k.value(), e))?,
            );
        }
        Ok(out)
    }

    /// One release.
    pub fn release(&self, name: &str) -> Result<Option<v2::ReleaseRecord>, StoreError> {
        let Some(t) = open_optional(&self.txn, tables::RELEASES)? else { return Ok(None) };
        let Some(v) = t.get(name)? else { return Ok(None) };
        records::from_bytes(v.value())
            .map(Some)
            .map_err(|e| StoreError::corrupt("releases", name, e))
    }

    /// The bytes of one blob, checked against the hash they are stored under.
    pub fn blob(&self, hash: &[u8; 32]) -> Result<Vec<u8>, StoreError> {
        let hex = blake3::Hash::from(*hash).to_hex().to_string();
        let t = open_optional(&self.txn, tables::BLOBS)?
            .ok_or_else(|| StoreError::corrupt("blobs", &hex, "missing"))?;
        let v =
            t.get(hash.as_slice())?.ok_or_else(|| StoreError::corrupt("blobs", &hex, "missing"))?;
        let bytes = v.value().to_vec();
        if blake3::hash(&bytes).as_bytes() != hash {
            return Err(StoreError::corrupt("blobs", &hex, "its bytes do not match their hash"));
        }
        Ok(bytes)
    }

    /// Everything one object of release `rel` has, from the frozen blobs.
    pub fn release_object(
        &self,
        rel: &v2::ReleaseRecord,
        e: &v1::ReleaseEntry,
    ) -> Result<ObjectBytes, StoreError> {
        let record = decode_object(&e.key, &self.blob(&e.object)?)?;
        let layout = rel.sdf_layout;
        Ok(ObjectBytes {
            record,
            mesh: self.blob(&e.mesh)?,
            sdf: e
                .sdf
                .as_ref()
                .map(|h| self.blob(h).map(|bytes| SdfBytes { layout, bytes }))
                .transpose()?,
            grasps: e.grasps.as_ref().map(|h| self.blob(h)).transpose()?,
            features: None,
            approaches: None,
            embedding: None,
        })
    }

    /// The SDF table, for zero-copy grid reads. Keep it open while querying many grids.
    pub fn sdfs(&self) -> Result<SdfTable, StoreError> {
        Ok(SdfTable { table: open_optional(&self.txn, tables::SDFS)? })
    }
}

fn keys_of<V: redb::Value + 'static>(
    t: Option<redb::ReadOnlyTable<&'static str, V>>,
) -> Result<Vec<String>, StoreError> {
    let mut out = Vec::new();
    if let Some(t) = t {
        for item in t.iter()? {
            out.push(item?.0.value().to_string());
        }
    }
    Ok(out)
}

/// Every record of an embeddings table, in key order, each validated on its own.
fn embeddings_in(
    t: &impl ReadableTable<&'static str, tables::Rec<tables::EmbeddingV1>>,
) -> Result<Listing<v1::EmbeddingRecord>, StoreError> {
    let mut out = Vec::new();
    for item in t.iter()? {
        let (k, v) = item?;
        let key = k.value().to_string();
        let rec =
            records::from_bytes(v.value()).map_err(|e| StoreError::corrupt("embeddings", &key, e));
        out.push((key, rec));
    }
    Ok(out)
}

/// The stored length of `key`'s value, if any.
fn value_len<V: redb::Value + 'static>(
    t: Option<redb::ReadOnlyTable<&'static str, V>>,
    key: &str,
) -> Result<Option<usize>, StoreError> {
    Ok(match t {
        Some(t) => t.get(key)?.map(|v| V::as_bytes(&v.value()).as_ref().len()),
        None => None,
    })
}

/// A feature set's parameters and hashes, read without decoding its values.
#[derive(Clone, Debug, PartialEq)]
pub struct FeaturesHeader {
    pub params: v1::FeatureParamsRecord,
    pub content_hash: [u8; 32],
    pub grasps_hash: [u8; 32],
}

/// Decodes a stored feature set into its in-memory form (the fields of `v1::FeatureSetRecord`).
fn decode_features(key: &str, bytes: &[u8]) -> Result<v1::FeatureSetRecord, StoreError> {
    let stored: v2::FeatureSetRecord =
        records::from_bytes(bytes).map_err(|e| StoreError::corrupt("features", key, e))?;
    let rec = stored.decode().map_err(|e| StoreError::corrupt("features", key, e))?;
    let n = rec.valid.len();
    if (rec.len as usize).checked_mul(n) != Some(rec.values.len()) {
        return Err(StoreError::corrupt(
            "features",
            key,
            format!("{} values for {n} grasps of {} each", rec.values.len(), rec.len),
        ));
    }
    Ok(rec)
}

/// Everything stored for one object, as bytes (validated when read).
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectBytes {
    pub record: v1::ObjectRecord,
    pub mesh: Vec<u8>,
    pub sdf: Option<SdfBytes>,
    pub grasps: Option<Vec<u8>>,
    /// Not part of releases (they freeze the grasp data, not the derived search data).
    pub features: Option<Vec<u8>>,
    /// Not part of releases either (a v1 release entry has no place for them).
    pub approaches: Option<Vec<u8>>,
    pub embedding: Option<Vec<u8>>,
}

/// A grid record's bytes and the schema version of their layout: 2 for this file's `sdf` table,
/// 1 for a grid a release froze under schema 1.
#[derive(Clone, Debug, PartialEq)]
pub struct SdfBytes {
    pub layout: u32,
    pub bytes: Vec<u8>,
}

impl SdfBytes {
    /// The grid and its provenance, validated.
    pub fn decode(
        &self,
        key: &str,
    ) -> Result<(v1::SdfParamsRecord, [u8; 32], crate::sdf::SdfGrid), StoreError> {
        v2::decode_sdf_bytes(&self.bytes, self.layout)
            .map_err(|e| StoreError::corrupt("sdf", key, e))
    }
}

/// Opens a table that files written before it existed may lack; such a file reads as empty.
fn open_optional<K: redb::Key + 'static, V: redb::Value + 'static>(
    txn: &redb::ReadTransaction,
    def: redb::TableDefinition<K, V>,
) -> Result<Option<redb::ReadOnlyTable<K, V>>, StoreError> {
    match txn.open_table(def) {
        Ok(t) => Ok(Some(t)),
        Err(redb::TableError::TableDoesNotExist(_)) => Ok(None),
        Err(e) => Err(e.into()),
    }
}

/// Read access to stored grids.
pub struct SdfTable {
    table: Option<redb::ReadOnlyTable<&'static str, tables::Rec<tables::SdfV2>>>,
}

impl SdfTable {
    pub fn has(&self, key: &str) -> Result<bool, StoreError> {
        match &self.table {
            None => Ok(false),
            Some(t) => Ok(t.get(key)?.is_some()),
        }
    }

    /// The stored bytes of one grid, still inside the database page cache.
    pub fn get(&self, key: &str) -> Result<Option<SdfGuard<'_>>, StoreError> {
        let Some(t) = &self.table else { return Ok(None) };
        Ok(t.get(key)?.map(|guard| SdfGuard { guard, key: key.to_string() }))
    }

    /// Every stored key, in order.
    pub fn keys(&self) -> Result<Vec<String>, StoreError> {
        let mut out = Vec::new();
        if let Some(t) = &self.table {
            for item in t.iter()? {
                out.push(item?.0.value().to_string());
            }
        }
        Ok(out)
    }
}

/// One stored grid. [`SdfGuard::record`] validates it once and hands out a borrowed view.
pub struct SdfGuard<'t> {
    guard: redb::AccessGuard<'t, tables::Rec<tables::SdfV2>>,
    key: String,
}

impl SdfGuard<'_> {
    /// The validated archived record, read in place (its header fields need no decoding).
    pub fn record(&self) -> Result<&v2::ArchivedSdfRecord, StoreError> {
        v2::ArchivedSdfRecord::access(self.guard.value())
            .map_err(|e| StoreError::corrupt("sdf", &self.key, e))
    }

    /// The decoded f32 grid (one copy out of the record; about 1.4 ms for 100^3).
    pub fn grid(&self) -> Result<crate::sdf::SdfGrid, StoreError> {
        self.record()?.decode().map_err(|e| StoreError::corrupt("sdf", &self.key, e))
    }

    pub fn len_bytes(&self) -> usize {
        self.guard.value().len()
    }
}

fn decode_object(key: &str, bytes: &[u8]) -> Result<v1::ObjectRecord, StoreError> {
    let rec: v1::ObjectRecord = records::from_bytes(bytes)
        .map_err(|e: RecordError| StoreError::corrupt("objects", key, e))?;
    if rec.key != key {
        return Err(StoreError::corrupt(
            "objects",
            key,
            format!("record names another key {:?}", rec.key),
        ));
    }
    Ok(rec)
}

/// A write transaction. Dropping it without `commit` discards everything it did.
pub struct WriteTx<'s> {
    txn: redb::WriteTransaction,
    generation: u64,
    store: &'s Store,
}

impl WriteTx<'_> {
    /// Runs one write of this transaction, naming the file when the disk fills up: redb flushes
    /// pages while a large transaction is still open, not only when it commits.
    fn located<T>(
        &mut self,
        write: impl FnOnce(&mut Self) -> Result<T, StoreError>,
    ) -> Result<T, StoreError> {
        let store = self.store;
        write(self).map_err(|e| e.in_file(&store.path))
    }

    /// An object's record as this transaction sees it.
    pub fn object(&self, key: &str) -> Result<Option<v1::ObjectRecord>, StoreError> {
        let t = self.txn.open_table(tables::OBJECTS)?;
        let Some(v) = t.get(key)? else { return Ok(None) };
        decode_object(key, v.value()).map(Some)
    }

    /// The generation this transaction commits as.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// Inserts or replaces an object with its mesh. Anything derived from an older version of
    /// the object is removed in the same transaction, so no stage ever describes another mesh.
    pub fn put_object(&mut self, rec: &v1::ObjectRecord, mesh: &TriMesh) -> Result<(), StoreError> {
        self.put_object_encoded(rec, &v1::MeshRecord::from_mesh(mesh).encode())
    }

    /// [`Self::put_object`] with the mesh already encoded by [`v1::MeshRecord::encode`], so
    /// callers can compress in parallel outside the transaction.
    pub fn put_object_encoded(
        &mut self,
        rec: &v1::ObjectRecord,
        mesh_bytes: &[u8],
    ) -> Result<(), StoreError> {
        self.located(|tx| {
            tx.remove_object(&rec.key)?;
            let bytes = records::to_bytes(rec);
            tx.txn.open_table(tables::OBJECTS)?.insert(rec.key.as_str(), bytes.as_slice())?;
            tx.txn.open_table(tables::MESHES)?.insert(rec.key.as_str(), mesh_bytes)?;
            tx.update_summary(&rec.key, |s| s.set_record("mesh", Some(mesh_bytes.len())))
        })
    }

    /// Removes an object and everything derived from it; true if it existed.
    /// Rewrites an object's record with new metadata (its category) and the same content: the
    /// mesh and every derived record stay, as they depend on the content alone.
    pub fn put_object_record(&mut self, rec: &v1::ObjectRecord) -> Result<(), StoreError> {
        self.located(|tx| {
            match tx.object(&rec.key)? {
                Some(old) if old.content_hash == rec.content_hash => {}
                _ => {
                    return Err(StoreError::corrupt(
                        "objects",
                        &rec.key,
                        "a metadata update must keep the object's content",
                    ));
                }
            }
            let bytes = records::to_bytes(rec);
            tx.txn.open_table(tables::OBJECTS)?.insert(rec.key.as_str(), bytes.as_slice())?;
            Ok(())
        })
    }

    pub fn remove_object(&mut self, key: &str) -> Result<bool, StoreError> {
        self.located(|tx| {
            let existed = tx.txn.open_table(tables::OBJECTS)?.remove(key)?.is_some();
            tx.txn.open_table(tables::MESHES)?.remove(key)?;
            tx.txn.open_table(tables::SDFS)?.remove(key)?;
            tx.txn.open_table(tables::GRASPS)?.remove(key)?;
            tx.txn.open_table(tables::FEATURES)?.remove(key)?;
            tx.txn.open_table(tables::EMBEDDINGS)?.remove(key)?;
            tx.remove_approaches(key)?;
            tx.txn.open_table(tables::SUMMARIES)?.remove(key)?;
            Ok(existed)
        })
    }

    /// Writes everything of one object from [`ReadTx::object_bytes`] (another file's), replacing
    /// what this file had for the key. The record's generation becomes this transaction's.
    pub fn put_object_bytes(&mut self, obj: &ObjectBytes) -> Result<(), StoreError> {
        self.located(|tx| {
            let mut rec = obj.record.clone();
            rec.generation = tx.generation;
            tx.put_object_encoded(&rec, &obj.mesh)?;
            let key = rec.key.as_str();
            let mut sdf_len = None;
            if let Some(b) = &obj.sdf {
                let bytes = match b.layout {
                    2 => b.bytes.clone(),
                    _ => {
                        // A grid frozen under schema 1 is stored in this schema's layout.
                        let (params, hash, grid) = b.decode(key)?;
                        records::to_bytes(&v2::SdfRecord::from_grid(params, hash, &grid))
                    }
                };
                tx.txn.open_table(tables::SDFS)?.insert(key, bytes.as_slice())?;
                sdf_len = Some(bytes.len());
            }
            let mut grasps = None;
            if let Some(b) = &obj.grasps {
                let set: v1::GraspSetRecord =
                    records::from_bytes(b).map_err(|e| StoreError::corrupt("grasps", key, e))?;
                grasps = Some(set);
                tx.txn.open_table(tables::GRASPS)?.insert(key, b.as_slice())?;
            }
            if let Some(b) = &obj.features {
                tx.txn.open_table(tables::FEATURES)?.insert(key, b.as_slice())?;
            }
            if let Some(b) = &obj.approaches {
                tx.put_approach_bytes(key, b)?;
            }
            let mut index = false;
            if let Some(b) = &obj.embedding {
                let e: v1::EmbeddingRecord = records::from_bytes(b)
                    .map_err(|e| StoreError::corrupt("embeddings", key, e))?;
                index = e.pca_id.is_some();
                tx.txn.open_table(tables::EMBEDDINGS)?.insert(key, b.as_slice())?;
            }
            tx.update_summary(key, |s| {
                s.set_record("sdf", sdf_len);
                s.set_grasps(grasps.as_ref());
                s.set_bytes("grasps", obj.grasps.as_ref().map_or(0, Vec::len));
                s.set_record("features", obj.features.as_ref().map(Vec::len));
                s.set_record("approaches", obj.approaches.as_ref().map(Vec::len));
                s.set_record("embedding", obj.embedding.as_ref().map(Vec::len));
                s.set("index", index);
            })
        })
    }

    /// Freezes the current contents (as `snapshot` sees them) as release `name`: every record
    /// goes into `blobs` under its BLAKE3 hash (once, however many releases share it). A name
    /// already taken is refused ([`StoreError::ReleaseExists`]): releases never change.
    pub fn create_release(
        &mut self,
        snapshot: &ReadTx,
        name: &str,
        note: Option<&str>,
        with_sdf: bool,
        created_unix: u64,
    ) -> Result<v2::ReleaseRecord, StoreError> {
        self.located(|tx| {
            if name.is_empty() || name.chars().any(|c| c.is_control() || c == '/') {
                return Err(StoreError::BadReleaseName { name: name.to_string() });
            }
            // Releases never change: a name is taken once, in this transaction's own view, so two
            // writers cannot both create it (redb serialises write transactions).
            if tx.txn.open_table(tables::RELEASES)?.get(name)?.is_some() {
                return Err(StoreError::ReleaseExists {
                    path: tx.store.path.clone(),
                    name: name.to_string(),
                });
            }
            let mut blobs = tx.txn.open_table(tables::BLOBS)?;
            let mut put = |bytes: &[u8]| -> Result<[u8; 32], StoreError> {
                let h: [u8; 32] = blake3::hash(bytes).into();
                if blobs.get(h.as_slice())?.is_none() {
                    blobs.insert(h.as_slice(), bytes)?;
                }
                Ok(h)
            };
            let mut entries = Vec::new();
            let mut digest = blake3::Hasher::new();
            for o in snapshot.objects()? {
                let Some(b) = snapshot.object_bytes(&o.key)? else { continue };
                let mut rec = b.record.clone();
                rec.generation = 0;
                let e = v1::ReleaseEntry {
                    key: o.key.clone(),
                    object: put(&records::to_bytes(&rec))?,
                    mesh: put(&b.mesh)?,
                    grasps: b.grasps.as_deref().map(&mut put).transpose()?,
                    sdf: match (&b.sdf, with_sdf) {
                        (Some(s), true) => Some(put(&s.bytes)?),
                        _ => None,
                    },
                };
                for part in [
                    e.key.as_bytes(),
                    &e.object,
                    &e.mesh,
                    e.grasps.as_ref().map_or(&[][..], |h| &h[..]),
                    e.sdf.as_ref().map_or(&[][..], |h| &h[..]),
                ] {
                    digest.update(&(part.len() as u64).to_le_bytes());
                    digest.update(part);
                }
                entries.push(e);
            }
            drop(blobs);
            let rec = v2::ReleaseRecord {
                sdf_layout: 2,
                name: name.to_string(),
                note: note.map(str::to_string),
                generation: snapshot.meta()?.generation,
                tool_version: meta::TOOL_VERSION.to_string(),
                created_unix,
                with_sdf,
                objects: entries,
                digest: digest.finalize().into(),
            };
            tx.txn
                .open_table(tables::RELEASES)?
                .insert(name, records::to_bytes(&rec).as_slice())?;
            Ok(rec)
        })
    }

    /// Sets a string in the `meta` table.
    pub fn set_meta_str(&mut self, key: &str, value: &str) -> Result<(), StoreError> {
        self.located(|tx| {
            let mut m = tx.txn.open_table(tables::META)?;
            meta::write_str(&mut m, key, value)
        })
    }

    /// Stores an object's grasp set, replacing any older one.
    pub fn put_grasps(&mut self, key: &str, rec: &v1::GraspSetRecord) -> Result<(), StoreError> {
        self.located(|tx| {
            let bytes = records::to_bytes(rec);
            tx.txn.open_table(tables::GRASPS)?.insert(key, bytes.as_slice())?;
            tx.update_summary(key, |s| {
                s.set_grasps(Some(rec));
                s.set_bytes("grasps", bytes.len());
            })
        })
    }

    /// Changes the stored summary of `key` (starting from an empty one).
    pub(super) fn update_summary(
        &mut self,
        key: &str,
        change: impl FnOnce(&mut v2::SummaryRecord),
    ) -> Result<(), StoreError> {
        let mut t = self.txn.open_table(tables::SUMMARIES)?;
        let mut rec: v2::SummaryRecord = match t.get(key)? {
            Some(v) => records::from_bytes(v.value())
                .map_err(|e| StoreError::corrupt("summaries", key, e))?,
            None => v2::SummaryRecord::default(),
        };
        change(&mut rec);
        t.insert(key, records::to_bytes(&rec).as_slice())?;
        Ok(())
    }

    /// Stores an object's grasp features, replacing any older ones.
    pub fn put_features(
        &mut self,
        key: &str,
        rec: &v1::FeatureSetRecord,
    ) -> Result<(), StoreError> {
        self.located(|tx| {
            let bytes = records::to_bytes(&v2::FeatureSetRecord::encode(rec));
            tx.txn.open_table(tables::FEATURES)?.insert(key, bytes.as_slice())?;
            tx.update_summary(key, |s| s.set_record("features", Some(bytes.len())))
        })
    }

    /// Stores an object's embedding record, replacing any older one.
    pub fn put_embedding(
        &mut self,
        key: &str,
        rec: &v1::EmbeddingRecord,
    ) -> Result<(), StoreError> {
        self.located(|tx| {
            let bytes = records::to_bytes(rec);
            tx.txn.open_table(tables::EMBEDDINGS)?.insert(key, bytes.as_slice())?;
            let index = rec.pca_id.is_some();
            tx.update_summary(key, |s| {
                s.set_record("embedding", Some(bytes.len()));
                s.set("index", index);
            })
        })
    }

    /// Every embedding record as this transaction sees it, in key order.
    pub fn embeddings(&self) -> Result<Listing<v1::EmbeddingRecord>, StoreError> {
        embeddings_in(&self.txn.open_table(tables::EMBEDDINGS)?)
    }

    /// The similarity index as this transaction sees it.
    pub fn similarity(&self) -> Result<Option<v1::SimilarityIndexRecord>, StoreError> {
        let t = self.txn.open_table(tables::SIMILARITY)?;
        let Some(v) = t.get(tables::SIMILARITY_KEY)? else { return Ok(None) };
        records::from_bytes(v.value())
            .map(Some)
            .map_err(|e| StoreError::corrupt("similarity", tables::SIMILARITY_KEY, e))
    }

    /// Replaces the similarity index, or removes it (`None`).
    pub fn put_similarity(
        &mut self,
        rec: Option<&v1::SimilarityIndexRecord>,
    ) -> Result<(), StoreError> {
        self.located(|tx| {
            let mut t = tx.txn.open_table(tables::SIMILARITY)?;
            match rec {
                Some(rec) => {
                    t.insert(tables::SIMILARITY_KEY, records::to_bytes(rec).as_slice())?;
                }
                None => {
                    t.remove(tables::SIMILARITY_KEY)?;
                }
            }
            Ok(())
        })
    }

    /// Stores a CNN model file under its id (once).
    pub fn put_model(&mut self, rec: &v1::ModelRecord) -> Result<(), StoreError> {
        self.located(|tx| {
            let mut t = tx.txn.open_table(tables::MODELS)?;
            if t.get(rec.id.as_str())?.is_none() {
                t.insert(rec.id.as_str(), records::to_bytes(rec).as_slice())?;
            }
            Ok(())
        })
    }

    /// Stores an object's grid (encoded by [`v2::SdfRecord::from_grid`]), replacing any older
    /// one.
    pub fn put_sdf(&mut self, key: &str, rec: &v2::SdfRecord) -> Result<(), StoreError> {
        self.located(|tx| {
            let bytes = records::to_bytes(rec);
            tx.txn.open_table(tables::SDFS)?.insert(key, bytes.as_slice())?;
            tx.update_summary(key, |s| s.set_record("sdf", Some(bytes.len())))
        })
    }

    /// Commits the data together with the new generation and the writer's version.
    pub fn commit(self) -> Result<u64, StoreError> {
        let WriteTx { txn, generation, store } = self;
        let commit = || -> Result<u64, StoreError> {
            {
                let mut m = txn.open_table(tables::META)?;
                meta::write_u64(&mut m, meta::GENERATION_KEY, generation)?;
                meta::write_str(&mut m, meta::TOOL_VERSION_KEY, meta::TOOL_VERSION)?;
            }
            txn.commit()?;
            Ok(generation)
        };
        commit().map_err(|e| e.in_file(&store.path))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{Error, ErrorKind};

    /// Redb reports a full disk as a bare I/O error; the store names its file. EDQUOT (122 on
    /// Linux) is the same situation for a user over quota.
    #[test]
    fn a_full_disk_or_quota_names_the_file_and_other_io_errors_pass_through() {
        let path = Path::new("/data/dexnet.redb");
        let mut causes = vec![Error::from(ErrorKind::StorageFull), Error::from_raw_os_error(28)];
        if cfg!(target_os = "linux") {
            causes.push(Error::from_raw_os_error(122));
        }
        for io in causes {
            let shown = io.to_string();
            match StoreError::Db(redb::Error::Io(io)).in_file(path) {
                StoreError::DiskFull(d) => {
                    assert_eq!(d.path, path);
                    let msg = d.to_string();
                    assert!(msg.starts_with("the disk holding /data/dexnet.redb is full"), "{msg}");
                    assert!(msg.contains("run the same command again"), "{msg}");
                }
                other => panic!("{shown}: {other}"),
            }
        }
        let other = StoreError::Db(redb::Error::Io(Error::from(ErrorKind::PermissionDenied)));
        assert!(matches!(other.in_file(path), StoreError::Db(redb::Error::Io(_))));
    }
}

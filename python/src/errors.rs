//! Rust errors as Python exceptions. The classes live in `dexnet/errors.py` (so they can also
//! derive from `KeyError` and `LookupError`); this module picks one per error and gives it the
//! message the command line prints: the error and its causes joined with ": ", as `{:#}` does.

use dexnet::export::source::SourceError;
use dexnet::pipeline::meshfile::MeshFileError;
use dexnet::pipeline::plan::PlanSetupError;
use dexnet::pipeline::similar::{EmbedFileError, QueryError};
use dexnet::pipeline::snapshot::SnapshotError;
use dexnet::store::StoreError;
use pyo3::exceptions::{PyFileNotFoundError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;

/// Which exception class an error becomes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// `FileNotFoundError`: no database (or mesh file) at the path.
    NotFound,
    /// `ValueError`: an argument out of range or of the wrong form.
    Value,
    /// `dexnet.DatabaseError`: not a dexnet database, or damaged.
    Database,
    /// `dexnet.SchemaError`: another schema version (`dexnet migrate`, or a newer dexnet).
    Schema,
    /// `dexnet.BusyError`: another process holds the file.
    Busy,
    /// `dexnet.NoObjectError` (also a `KeyError`).
    NoObject,
    /// `dexnet.NoReleaseError` (also a `KeyError`).
    NoRelease,
    /// `dexnet.MissingStageError` (also a `LookupError`): the data is not built yet.
    MissingStage,
    /// `dexnet.Error`: anything else.
    Other,
}

impl Kind {
    fn class_name(self) -> &'static str {
        match self {
            Kind::NotFound | Kind::Value => "",
            Kind::Database => "DatabaseError",
            Kind::Schema => "SchemaError",
            Kind::Busy => "BusyError",
            Kind::NoObject => "NoObjectError",
            Kind::NoRelease => "NoReleaseError",
            Kind::MissingStage => "MissingStageError",
            Kind::Other => "Error",
        }
    }
}

pub use dexnet::pipeline::sentence;

/// A Python exception of `kind` with message `msg`.
pub fn raise(kind: Kind, msg: String) -> PyErr {
    match kind {
        Kind::NotFound => PyFileNotFoundError::new_err(msg),
        Kind::Value => PyValueError::new_err(msg),
        _ => Python::attach(|py| {
            let class = py
                .import("dexnet.errors")
                .and_then(|m| m.getattr(kind.class_name()))
                .and_then(|c| c.call1((msg.clone(),)));
            match class {
                Ok(instance) => PyErr::from_value(instance),
                // The package's Python half is missing (the module imported on its own).
                Err(_) => PyRuntimeError::new_err(msg),
            }
        }),
    }
}

/// The class of a store error.
pub fn store_kind(e: &StoreError) -> Kind {
    match e {
        StoreError::Missing { .. } => Kind::NotFound,
        StoreError::Busy { .. } => Kind::Busy,
        StoreError::NotADatabase { .. }
        | StoreError::Damaged { .. }
        | StoreError::Corrupt { .. }
        | StoreError::Db(_) => Kind::Database,
        StoreError::UpgradeRequired { .. }
        | StoreError::TooOld { .. }
        | StoreError::TooNew { .. } => Kind::Schema,
        StoreError::NoObject { .. } => Kind::NoObject,
        StoreError::BadReleaseName { .. } => Kind::Value,
        _ => Kind::Other,
    }
}

fn query_kind(e: &QueryError) -> Kind {
    match e {
        QueryError::Store(s) => store_kind(s),
        QueryError::NoIndex(_) | QueryError::NotIndexed { .. } => Kind::MissingStage,
        QueryError::Damaged { .. } => Kind::Database,
        _ => Kind::Other,
    }
}

fn mesh_file_kind(e: &MeshFileError) -> Kind {
    match e {
        MeshFileError::Read { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            Kind::NotFound
        }
        MeshFileError::NotAMesh { .. }
        | MeshFileError::Parse { .. }
        | MeshFileError::Preprocess { .. } => Kind::Value,
        _ => Kind::Other,
    }
}

fn embed_kind(e: &EmbedFileError) -> Kind {
    match e {
        EmbedFileError::Query(q) => query_kind(q),
        EmbedFileError::File(f) => mesh_file_kind(f),
        EmbedFileError::Store(s) => store_kind(s),
        EmbedFileError::ModelChanged { .. } => Kind::MissingStage,
        _ => Kind::Other,
    }
}

fn plan_kind(e: &PlanSetupError) -> Kind {
    match e {
        PlanSetupError::Store(s) => store_kind(s),
        PlanSetupError::Plan(_) | PlanSetupError::NoIterations => Kind::Value,
        PlanSetupError::Missing { .. }
        | PlanSetupError::NoPriors(_)
        | PlanSetupError::NoSdf(_)
        | PlanSetupError::NoCandidates(_) => Kind::MissingStage,
        PlanSetupError::Bandwidths(_) | PlanSetupError::BadSdf { .. } => Kind::Database,
        PlanSetupError::Embed(e) => embed_kind(e),
        PlanSetupError::File(f) => mesh_file_kind(f),
        _ => Kind::Other,
    }
}

/// An error on its way to Python: its class and the command line's sentence. Made where the
/// interpreter may be detached (reads run without the GIL), raised once it is attached again.
#[derive(Debug)]
pub struct Failure {
    pub kind: Kind,
    pub msg: String,
}

impl Failure {
    pub fn new(kind: Kind, msg: impl Into<String>) -> Failure {
        Failure { kind, msg: msg.into() }
    }
}

impl From<Failure> for PyErr {
    fn from(f: Failure) -> PyErr {
        raise(f.kind, f.msg)
    }
}

/// A library error as the [`Failure`] the package documents for it.
pub trait IntoFailure {
    fn into_failure(self) -> Failure;
}

macro_rules! into_failure {
    ($t:ty, $kind:expr) => {
        impl IntoFailure for $t {
            fn into_failure(self) -> Failure {
                let kind: fn(&$t) -> Kind = $kind;
                Failure { kind: kind(&self), msg: sentence(&self) }
            }
        }
    };
}
into_failure!(StoreError, store_kind);
into_failure!(QueryError, query_kind);
into_failure!(EmbedFileError, embed_kind);
into_failure!(PlanSetupError, plan_kind);
into_failure!(SourceError, |e| match e {
    SourceError::Store(s) => store_kind(s),
    SourceError::NoRelease(_) => Kind::NoRelease,
    SourceError::NoGrids(_) => Kind::MissingStage,
    _ => Kind::Other,
});

into_failure!(SnapshotError, |e| match e {
    SnapshotError::Store(s) => store_kind(s),
    SnapshotError::Source(SourceError::Store(s)) => store_kind(s),
    SnapshotError::Source(SourceError::NoRelease(_)) => Kind::NoRelease,
    SnapshotError::Source(SourceError::NoGrids(_)) | SnapshotError::Missing(_) =>
        Kind::MissingStage,
    _ => Kind::Other,
});

impl IntoFailure for Failure {
    fn into_failure(self) -> Failure {
        self
    }
}

/// `result.map_err(IntoFailure::into_failure)`, shorter.
pub trait OrFail<T> {
    fn or_fail(self) -> Result<T, Failure>;
}

impl<T, E: IntoFailure> OrFail<T> for Result<T, E> {
    fn or_fail(self) -> Result<T, Failure> {
        self.map_err(IntoFailure::into_failure)
    }
}

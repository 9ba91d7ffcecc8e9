//! Reading a mesh file that is not in the database (`similar --mesh`, `plan --mesh`): parsed and
//! brought into the canonical frame exactly as `import` does, without touching the database.

use std::path::{Path, PathBuf};

use crate::mesh::import::{self, Format, ParseError};
use crate::mesh::preprocess::{self, Canonical, PreprocessError};

/// Why a mesh file could not be read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MeshFileError {
    #[error("{} is not a mesh file (expected .obj, .off, .ply, .stl or .wrl)", path.display())]
    NotAMesh { path: PathBuf },
    #[error("cannot read {}: {source}", path.display())]
    Read { path: PathBuf, source: std::io::Error },
    #[error("cannot parse {}: {source}", path.display())]
    Parse { path: PathBuf, source: ParseError },
    #[error("cannot preprocess {}: {source}", path.display())]
    Preprocess { path: PathBuf, source: PreprocessError },
}

/// A mesh file in dexnet's canonical frame, with the BLAKE3 of its bytes (its content hash).
pub struct MeshFile {
    pub canonical: Canonical,
    pub content_hash: [u8; 32],
}

/// Reads `path` and brings it into the canonical frame (`scanned` keeps its metric scale).
pub fn read(path: &Path, scanned: bool) -> Result<MeshFile, MeshFileError> {
    let p = || path.to_path_buf();
    let format = Format::from_path(path).ok_or_else(|| MeshFileError::NotAMesh { path: p() })?;
    let bytes = std::fs::read(path).map_err(|source| MeshFileError::Read { path: p(), source })?;
    let mesh = import::parse(&bytes, format)
        .map_err(|source| MeshFileError::Parse { path: p(), source })?;
    let canonical = preprocess::canonicalize(&mesh, scanned)
        .map_err(|source| MeshFileError::Preprocess { path: p(), source })?;
    Ok(MeshFile { canonical, content_hash: blake3::hash(&bytes).into() })
}

//! Reading a mesh file given on the command line (`similar --mesh`, `plan --mesh`): parsed and
//! brought into the canonical frame exactly as `import` does, without touching the database.

use std::path::Path;

use anyhow::Context;

use crate::mesh::TriMesh;
use crate::mesh::import::{self, Format};
use crate::mesh::preprocess;

/// The file's mesh in dexnet's canonical frame (`scanned` keeps its metric scale).
pub fn canonical_mesh(path: &Path, scanned: bool) -> anyhow::Result<TriMesh> {
    let format = Format::from_path(path).with_context(|| {
        format!("{} is not a mesh file (expected .obj, .off, .ply or .stl)", path.display())
    })?;
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mesh = import::parse(&bytes, format)
        .with_context(|| format!("cannot parse {}", path.display()))?;
    Ok(preprocess::canonicalize(&mesh, scanned)
        .with_context(|| format!("cannot preprocess {}", path.display()))?
        .mesh)
}

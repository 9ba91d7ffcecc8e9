//! TEMPORARY STUB until the SDF module lands.
use crate::mesh::TriMesh;
#[derive(Clone, Debug)]
pub struct SdfParams { pub dim: u32, pub padding: u32 }
impl Default for SdfParams { fn default() -> Self { SdfParams { dim: 100, padding: 5 } } }
pub struct SdfGrid { pub dim: u32, pub origin: [f64; 3], pub voxel_size: f64, pub values: Vec<f32> }
#[derive(Debug, thiserror::Error)]
pub enum SdfError { #[error("stub")] Stub }
pub fn compute(_m: &TriMesh, _p: &SdfParams) -> Result<SdfGrid, SdfError> { Err(SdfError::Stub) }

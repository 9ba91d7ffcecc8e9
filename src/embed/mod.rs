//! Shape embeddings (DESIGN 2.6): an object's 100-d vector `psi(O)` from 50 rendered depth views,
//! a CNN run by ONNX Runtime, max-pooling over the views, and a PCA fitted on the dataset; plus
//! a model-free D2 baseline with the same output shape.
//!
//! The stages, each in its own module:
//!
//! - [`render`]: the 50 cameras and the ray-cast depth views ([`render::render_views`]).
//! - [`model`]: the ONNX Runtime session ([`model::CnnModel`]) mapping views to per-view
//!   features, and their max-pool over views.
//! - [`pca`]: fitting and applying the PCA ([`pca::Pca`]), as plain, serialisable data.
//! - [`descriptor`]: the D2 shape distribution baseline ([`descriptor::d2`]).
//!
//! [`Embedder::pooled_features`] runs the first two on a preprocessed mesh; a PCA fitted on many
//! objects' pooled features ([`pca::Pca::fit`], with [`EMBED_DIM`] outputs) then maps each to its
//! embedding ([`pca::Pca::project`]). Records of an embedding should name both
//! [`model::CnnModel::id`] and [`pca::Pca::id`]. This module uses only `math` and `mesh`.

pub mod descriptor;
pub mod hnsw;
pub mod model;
pub mod pca;
pub mod render;

use crate::mesh::TriMesh;
use model::{CnnModel, ModelError};
use render::{ViewParams, Views};

/// Dimension of the embedding `psi(O)` (DESIGN 2.6).
pub const EMBED_DIM: usize = 100;

/// Length of the shipped model's per-view (and pooled) feature vector.
pub const FEATURE_DIM: usize = 128;

/// Renders views at the model's size and pools its features.
#[derive(Debug)]
pub struct Embedder {
    pub model: CnnModel,
    pub view: ViewParams,
}

impl Embedder {
    /// An embedder around `model`, rendering views at its input size and the default field of
    /// view.
    pub fn new(model: CnnModel) -> Embedder {
        let view = ViewParams { size: model.view_size(), ..ViewParams::default() };
        Embedder { model, view }
    }

    /// The 50 views of `mesh` (see [`render`] for the conventions).
    pub fn views(&self, mesh: &TriMesh) -> Views {
        render::render_views(mesh, &self.view)
    }

    /// The object's pooled CNN features (length [`CnnModel::feature_dim`]), before the PCA.
    pub fn pooled_features(&mut self, mesh: &TriMesh) -> Result<Vec<f32>, ModelError> {
        let views = self.views(mesh);
        self.model.pooled_features(&views)
    }
}

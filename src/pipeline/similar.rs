//! Similarity queries (DESIGN 2.6): the stored index loaded for search, the nearest stored
//! objects to an embedding, and embedding a mesh file that is not in the database with the
//! database's model and PCA (`similar --mesh`, `plan --mesh`).

use crate::embed::EMBED_DIM;
use crate::embed::hnsw::Index;
use crate::embed::pca::Pca;
use crate::records::v1::SimilarityIndexRecord;
use crate::store::{ReadTx, StoreError};

/// A loaded similarity index, ready for queries.
pub struct Similarity {
    pub record: SimilarityIndexRecord,
    pub pca: Pca,
    pub index: Index,
}

/// One neighbour of a query.
#[derive(Debug, Clone, PartialEq)]
pub struct Neighbor {
    pub key: String,
    pub category: Option<String>,
    pub distance: f32,
}

/// Why a similarity query failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum QueryError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error(
        "database {0} has no similarity index yet: run `dexnet build` (it needs ONNX Runtime for the embedding stage)"
    )]
    NoIndex(String),
    #[error("object {key} has no embedding in the index yet: run `dexnet build`")]
    NotIndexed { key: String },
    #[error(
        "the similarity index of {db} is damaged ({reason}); run `dexnet build --refit-pca` to rebuild it"
    )]
    Damaged { db: String, reason: String },
}

impl Similarity {
    /// Loads and validates the index of a snapshot.
    pub fn load(r: &ReadTx, db: &str) -> Result<Similarity, QueryError> {
        let record = match r.similarity() {
            Ok(Some(s)) => s,
            Ok(None) => return Err(QueryError::NoIndex(db.to_string())),
            Err(e) => return Err(QueryError::Damaged { db: db.into(), reason: e.to_string() }),
        };
        let damaged = |reason: String| QueryError::Damaged { db: db.into(), reason };
        let pca = Pca::from_bytes(&record.pca).map_err(|e| damaged(e.to_string()))?;
        let index = Index::from_bytes(&record.hnsw).map_err(|e| damaged(e.to_string()))?;
        if index.len() != record.keys.len() || index.dim() != EMBED_DIM || pca.dim_out != EMBED_DIM
        {
            return Err(damaged(format!(
                "{} graph items for {} keys",
                index.len(),
                record.keys.len()
            )));
        }
        if (0..index.len() as u64).any(|i| !index.contains(i)) {
            return Err(damaged("item ids are not 0..n".into()));
        }
        Ok(Similarity { record, pca, index })
    }

    /// The stored embedding of `key`, if the index covers it.
    pub fn embedding_of(&self, key: &str) -> Option<&[f32]> {
        let i = self.record.keys.iter().position(|k| k == key)?;
        self.index.vector(i as u64)
    }

    /// The `k` nearest stored objects to `q`, nearest first, leaving out `exclude` and objects
    /// removed or re-imported since the index was written.
    pub fn nearest(
        &self,
        r: &ReadTx,
        q: &[f32],
        k: usize,
        exclude: Option<&str>,
    ) -> Result<Vec<Neighbor>, QueryError> {
        self.nearest_where(r, q, k, exclude, &|_| true)
    }

    /// [`Self::nearest`] among the objects `allow` accepts (the experiment's prior split).
    pub fn nearest_where(
        &self,
        r: &ReadTx,
        q: &[f32],
        k: usize,
        exclude: Option<&str>,
        allow: &dyn Fn(&str) -> bool,
    ) -> Result<Vec<Neighbor>, QueryError> {
        if k == 0 {
            return Ok(Vec::new());
        }
        let mut want = k + 1;
        loop {
            let hits = self.index.search(q, want);
            let mut out = Vec::with_capacity(k);
            for (id, d) in &hits {
                let key = &self.record.keys[*id as usize];
                if Some(key.as_str()) == exclude || !allow(key) {
                    continue;
                }
                let Some(o) = r.object(key)? else { continue };
                let current = r.embedding(key)?.is_some_and(|e| {
                    e.content_hash == o.content_hash
                        && e.pca_id.as_deref() == Some(self.record.pca_id.as_str())
                });
                if current {
                    out.push(Neighbor {
                        key: key.clone(),
                        category: o.category.clone(),
                        distance: *d,
                    });
                    if out.len() == k {
                        return Ok(out);
                    }
                }
            }
            if hits.len() < want || want >= self.index.len() {
                return Ok(out);
            }
            want = (want * 2).min(self.index.len());
        }
    }
}

/// Why a mesh file could not be embedded for a query.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EmbedFileError {
    #[error(transparent)]
    Query(#[from] QueryError),
    #[error(transparent)]
    File(#[from] super::meshfile::MeshFileError),
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error(
        "the similarity index of {db} was made with model {index_model}, but the database's model is now {model}: run `dexnet build`"
    )]
    ModelChanged { db: String, index_model: String, model: String },
    #[error("cannot embed {path}: {source}")]
    Embed { path: String, source: crate::embed::model::ModelError },
    #[error("cannot project {path}: {reason}")]
    Project { path: String, reason: String },
}

/// The embedding `psi` of a mesh (already in the canonical frame) under the database's model and
/// the index's PCA, refusing an index fitted on another model's features. `what` names the mesh
/// in messages.
pub fn embed_mesh(
    r: &ReadTx,
    sim: &Similarity,
    mesh: &crate::mesh::TriMesh,
    what: &str,
    db: &str,
) -> Result<Vec<f32>, EmbedFileError> {
    let source = super::stages::embedding::ModelSource::of_database(r)?;
    if source.id != sim.record.model_id {
        return Err(EmbedFileError::ModelChanged {
            db: db.to_string(),
            index_model: sim.record.model_id.clone(),
            model: source.id,
        });
    }
    let embed = |source| EmbedFileError::Embed { path: what.to_string(), source };
    let mut embedder = crate::embed::Embedder::new(source.open().map_err(embed)?);
    let pooled = embedder.pooled_features(mesh).map_err(embed)?;
    sim.pca
        .project(&pooled)
        .map_err(|e| EmbedFileError::Project { path: what.to_string(), reason: e.to_string() })
}

/// What to find neighbours of.
pub enum Query<'a> {
    Key(&'a str),
    /// A mesh file, read as `import` would (`scanned` keeps its scale).
    File {
        path: &'a std::path::Path,
        scanned: bool,
    },
}

/// The answer to `dexnet similar`.
pub struct SimilarResult {
    /// The key or the file's path.
    pub query: String,
    /// The name and id of the CNN model the index was made with.
    pub model: (String, String),
    pub neighbors: Vec<Neighbor>,
}

impl SimilarResult {
    /// The `similar --json` document: what the command line prints, the Python package returns
    /// and the viewer's `/api/similar` answers.
    pub fn document(&self) -> serde_json::Value {
        let rows: Vec<_> = self
            .neighbors
            .iter()
            .map(|n| serde_json::json!({"key": n.key, "category": n.category, "distance": n.distance}))
            .collect();
        serde_json::json!({"query": self.query, "model": {"name": self.model.0, "id": self.model.1},
            "neighbors": rows})
    }
}

/// The `k` nearest stored objects to a stored object (never itself) or to a mesh file, in one
/// snapshot; the database is only read.
pub fn similar(
    r: &ReadTx,
    db: &str,
    query: Query<'_>,
    k: usize,
) -> Result<SimilarResult, EmbedFileError> {
    let sim = Similarity::load(r, db)?;
    let (name, vector, exclude) = match query {
        Query::Key(key) => {
            r.require_object(key)?;
            let v = sim
                .embedding_of(key)
                .ok_or_else(|| QueryError::NotIndexed { key: key.to_string() })?;
            (key.to_string(), v.to_vec(), Some(key))
        }
        Query::File { path, scanned } => {
            let file = super::meshfile::read(path, scanned)?;
            let what = path.display().to_string();
            let v = embed_mesh(r, &sim, &file.canonical.mesh, &what, db)?;
            (what, v, None)
        }
    };
    let neighbors = sim.nearest(r, &vector, k, exclude)?;
    let model = (sim.record.model_name.clone(), sim.record.model_id.clone());
    Ok(SimilarResult { query: name, model, neighbors })
}

//! The embedding stage (DESIGN 2.6): every object's 50 depth views through the CNN, max-pooled,
//! one record and one transaction per object. The PCA and the index over these come after, in
//! [`super::index`], because they depend on the whole dataset.
//!
//! Which model: `build --model PATH` names one and makes it the database's model (its bytes are
//! kept in the `models` table unless it is the shipped one); otherwise the database's model,
//! or the shipped model for a new database. Embeddings made by another model are recomputed.

use std::path::Path;
use std::sync::Mutex;

use rayon::prelude::*;

use super::Progress;
use super::build::{BuildOptions, BuildReport, Stage, StageFailure};
use crate::embed::Embedder;
use crate::embed::model::{CnnModel, ModelError, SHIPPED_MODEL, SHIPPED_MODEL_NAME};
use crate::records::v1::{EmbeddingRecord, ModelRecord};
use crate::store::{ReadTx, Store, StoreError};

/// `meta` key holding the id of the database's CNN model.
pub const MODEL_KEY: &str = "embedding_model";

/// Bump when rendering or pooling changes the pooled features.
pub const EMBED_ALGORITHM: u32 = 1;

/// The id of the model compiled into dexnet.
pub fn shipped_model_id() -> String {
    crate::embed::pca::short_hash(SHIPPED_MODEL)
}

/// What to run: the bytes and name of a model, and its id.
#[derive(Clone, Debug)]
pub struct ModelSource {
    pub id: String,
    pub name: String,
    pub bytes: std::borrow::Cow<'static, [u8]>,
}

impl ModelSource {
    pub fn shipped() -> ModelSource {
        ModelSource {
            id: shipped_model_id(),
            name: SHIPPED_MODEL_NAME.into(),
            bytes: SHIPPED_MODEL.into(),
        }
    }

    pub fn from_file(path: &Path) -> Result<ModelSource, ModelError> {
        let bytes = std::fs::read(path)
            .map_err(|source| ModelError::Read { path: path.to_path_buf(), source })?;
        let name = path
            .file_stem()
            .map_or_else(|| path.display().to_string(), |s| s.to_string_lossy().into_owned());
        Ok(ModelSource { id: crate::embed::pca::short_hash(&bytes), name, bytes: bytes.into() })
    }

    /// The database's model: the one its `meta` names, else the shipped one.
    pub fn of_database(r: &ReadTx) -> Result<ModelSource, StoreError> {
        let Some(id) = r.meta_str(MODEL_KEY)? else { return Ok(ModelSource::shipped()) };
        if id == shipped_model_id() {
            return Ok(ModelSource::shipped());
        }
        match r.model(&id)? {
            Some(m) => {
                if crate::embed::pca::short_hash(&m.onnx) != m.id || m.id != id {
                    return Err(StoreError::corrupt(
                        "models",
                        &id,
                        "its bytes do not match its id",
                    ));
                }
                Ok(ModelSource { id: m.id, name: m.name, bytes: m.onnx.into() })
            }
            None => Err(StoreError::corrupt(
                "meta",
                MODEL_KEY,
                format!("names model {id}, which is not in the models table"),
            )),
        }
    }

    pub fn open(&self) -> Result<CnnModel, ModelError> {
        CnnModel::from_bytes(&self.bytes, &self.name)
    }
}

/// Makes `model` the database's model (a no-op when it already is).
pub fn set_model(store: &Store, model: &ModelSource) -> Result<(), StoreError> {
    let r = store.read()?;
    if r.meta_str(MODEL_KEY)?.as_deref() == Some(model.id.as_str()) {
        return Ok(());
    }
    if r.meta_str(MODEL_KEY)?.is_none() && model.id == shipped_model_id() {
        return Ok(()); // the default needs no record
    }
    let mut tx = store.write()?;
    if model.id != shipped_model_id() {
        tx.put_model(&ModelRecord {
            id: model.id.clone(),
            name: model.name.clone(),
            onnx: model.bytes.to_vec(),
        })?;
    }
    tx.set_meta_str(MODEL_KEY, &model.id)?;
    tx.commit()?;
    Ok(())
}

/// Sessions for the worker threads: each `CnnModel` runs on one thread at a time.
struct Pool {
    source: ModelSource,
    idle: Mutex<Vec<Embedder>>,
}

impl Pool {
    fn run<T>(&self, f: impl FnOnce(&mut Embedder) -> T) -> Result<T, ModelError> {
        let taken = self.idle.lock().ok().and_then(|mut v| v.pop());
        let mut e = match taken {
            Some(e) => e,
            None => Embedder::new(self.source.open()?),
        };
        let out = f(&mut e);
        if let Ok(mut v) = self.idle.lock() {
            v.push(e);
        }
        Ok(out)
    }
}

/// One object's pooled features with `embedder`.
pub fn embedding_record(
    embedder: &mut Embedder,
    mesh: &crate::mesh::TriMesh,
    content_hash: [u8; 32],
) -> Result<EmbeddingRecord, String> {
    let pooled = embedder.pooled_features(mesh).map_err(|e| e.to_string())?;
    if pooled.is_empty() || pooled.iter().any(|x| !x.is_finite()) {
        return Err(format!(
            "model {} gave features that are not finite numbers",
            embedder.model.name()
        ));
    }
    Ok(EmbeddingRecord {
        content_hash,
        model_id: embedder.model.id().to_string(),
        model_name: embedder.model.name().to_string(),
        view_size: embedder.view.size as u32,
        pooled,
        pca_id: None,
        embedding: Vec::new(),
    })
}

pub(super) fn build(
    store: &Store,
    opts: &BuildOptions,
    progress: &dyn Progress,
    report: &mut BuildReport,
) -> Result<(), StoreError> {
    let source = match &opts.model {
        Some(path) => match ModelSource::from_file(path) {
            Ok(s) => s,
            Err(e) => {
                report.errors.push((Stage::Embedding, e.to_string()));
                return Ok(());
            }
        },
        None => ModelSource::of_database(&store.read()?)?,
    };
    let (todo, total) = {
        let r = store.read()?;
        let objects = r.objects()?;
        let mut todo = Vec::new();
        for o in &objects {
            let current = match r.embedding(&o.key) {
                Ok(Some(e)) => e.content_hash == o.content_hash && e.model_id == source.id,
                _ => false,
            };
            if !current {
                todo.push((o.key.clone(), o.content_hash));
            }
        }
        (todo, objects.len())
    };
    // Open one session first: a missing runtime or a bad model is one error, not one per object.
    let first = match source.open() {
        Ok(m) => Embedder::new(m),
        Err(e) => {
            report.errors.push((Stage::Embedding, e.to_string()));
            return Ok(());
        }
    };
    set_model(store, &source)?;
    let pool = Pool { source, idle: Mutex::new(vec![first]) };
    progress.start("embedding", todo.len() as u64);
    let batch = 2 * rayon::current_num_threads().max(1);
    let mut done = 0;
    for chunk in todo.chunks(batch) {
        let meshes = {
            let r = store.read()?;
            chunk.iter().map(|(k, _)| r.mesh(k)).collect::<Result<Vec<_>, _>>()?
        };
        let recs: Vec<Result<EmbeddingRecord, String>> = chunk
            .par_iter()
            .zip(meshes.par_iter())
            .map(|((key, hash), mesh)| {
                let mesh = mesh.as_ref().ok_or_else(|| format!("object {key} has no mesh"))?;
                pool.run(|e| embedding_record(e, mesh, *hash)).map_err(|e| e.to_string())?
            })
            .collect();
        for ((key, hash), rec) in chunk.iter().zip(recs) {
            match rec {
                Ok(rec) => {
                    let mut tx = store.write()?;
                    if tx.object(key)?.map(|o| o.content_hash) == Some(*hash) {
                        tx.put_embedding(key, &rec)?;
                        tx.commit()?;
                        done += 1;
                    }
                }
                Err(error) => report.failed.push(StageFailure {
                    key: key.clone(),
                    stage: Stage::Embedding,
                    error,
                }),
            }
            progress.advance(1);
        }
    }
    progress.finish();
    report.stages.push((Stage::Embedding, done, total - todo.len()));
    Ok(())
}

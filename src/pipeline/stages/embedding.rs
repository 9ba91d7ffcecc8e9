//! The embedding stage (DESIGN 2.6): every object's 50 depth views through the CNN, max-pooled,
//! one record per object. The PCA and the index over these come after, in the index stage,
//! because they depend on the whole dataset.
//!
//! Which model: `build --model PATH` names one and makes it the database's model (its bytes are
//! kept in the `models` table unless it is compiled in); otherwise the database's model, or the
//! shipped model for a new database. Embeddings made by another model are recomputed.
//!
//! The database's model is the one `meta` names; a database without that key (every database
//! built with the default model, which needs no record) uses the model its embeddings (or, with
//! none, its similarity index) were made with, so a database embedded with an earlier shipped model
//! (`dexnet-mvcnn32-v1`) keeps it rather than being silently re-embedded with the new default.

use std::path::Path;
use std::sync::Mutex;

use crate::embed::Embedder;
use crate::embed::model::{
    CnnModel, EARLIER_MODELS, ModelError, SHIPPED_MODEL, SHIPPED_MODEL_NAME,
};
use crate::pipeline::options::BuildOptions;
use crate::pipeline::stage::{Inputs, Needs, Provenance, Shape, Stage, StageError};
use crate::records::v1::{EmbeddingRecord, ModelRecord, ObjectRecord};
use crate::store::{ReadTx, Store, StoreError, WriteTx};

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

    /// The model `build --model` names: an ONNX file, or the name of a compiled-in model
    /// (`dexnet-mvcnn32-v2`, `dexnet-mvcnn32-v1`) when no such file exists.
    pub fn from_file(path: &Path) -> Result<ModelSource, ModelError> {
        if !path.exists() {
            let named = |name: &str, bytes: &'static [u8]| {
                (path.as_os_str() == name).then(|| ModelSource {
                    id: crate::embed::pca::short_hash(bytes),
                    name: name.to_string(),
                    bytes: bytes.into(),
                })
            };
            let found = std::iter::once((SHIPPED_MODEL_NAME, SHIPPED_MODEL))
                .chain(EARLIER_MODELS.iter().copied())
                .find_map(|(name, bytes)| named(name, bytes));
            if let Some(m) = found {
                return Ok(m);
            }
        }
        let bytes = std::fs::read(path)
            .map_err(|source| ModelError::Read { path: path.to_path_buf(), source })?;
        let name = path
            .file_stem()
            .map_or_else(|| path.display().to_string(), |s| s.to_string_lossy().into_owned());
        Ok(ModelSource { id: crate::embed::pca::short_hash(&bytes), name, bytes: bytes.into() })
    }

    /// A model compiled into dexnet (the shipped one or an earlier one), by id.
    pub fn built_in(id: &str) -> Option<ModelSource> {
        if id == shipped_model_id() {
            return Some(ModelSource::shipped());
        }
        EARLIER_MODELS.iter().find(|(_, bytes)| crate::embed::pca::short_hash(bytes) == id).map(
            |(name, bytes)| ModelSource {
                id: id.to_string(),
                name: (*name).to_string(),
                bytes: (*bytes).into(),
            },
        )
    }

    /// Whether this is the model new databases get.
    pub fn is_default(&self) -> bool {
        self.id == shipped_model_id()
    }

    /// The database's model ([`database_model_id`]): compiled in, or from the `models` table.
    pub fn of_database(r: &ReadTx) -> Result<ModelSource, StoreError> {
        let id = database_model_id(r)?;
        if let Some(m) = ModelSource::built_in(&id) {
            return Ok(m);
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
                format!("names model {id}, which is neither compiled in nor in the models table"),
            )),
        }
    }

    pub fn open(&self) -> Result<CnnModel, ModelError> {
        CnnModel::from_bytes(&self.bytes, &self.name)
    }
}

/// Makes `model` the database's model (a no-op when it already is, so a database that needs no
/// record gets none).
pub fn set_model(store: &Store, model: &ModelSource) -> Result<(), StoreError> {
    let r = store.read()?;
    if database_model_id(&r)? == model.id {
        return Ok(());
    }
    let mut tx = store.write()?;
    if ModelSource::built_in(&model.id).is_none() {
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
pub struct Pool {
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
) -> Result<EmbeddingRecord, StageError> {
    let pooled = embedder.pooled_features(mesh)?;
    if pooled.is_empty() || pooled.iter().any(|x| !x.is_finite()) {
        return Err(StageError::NotFinite { model: embedder.model.name().to_string() });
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

/// What an embedding depends on besides the object and the database's model (which is the
/// record's upstream): the rendering and pooling. Not stored in the record itself.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct EmbeddingParams {
    pub algorithm: u32,
}

/// The database's model id: the one `meta` names; without that key, the model of its first
/// embedding record, else of its similarity index; the shipped model's for a database with
/// none of them. The key is written only when a build changes the model, so an old database
/// whose records were made by an earlier default keeps naming that model. (The embedding record
/// comes first because it is small: the build asks once per object, and the index record holds
/// the whole graph.)
pub fn database_model_id(r: &ReadTx) -> Result<String, StoreError> {
    if let Some(id) = r.meta_str(MODEL_KEY)? {
        return Ok(id);
    }
    if let Some(id) = r.first_embedding_model()? {
        return Ok(id);
    }
    Ok(r.similarity()?.map_or_else(shipped_model_id, |sim| sim.model_id))
}

pub struct Embedding;

impl Stage for Embedding {
    type Params = EmbeddingParams;
    type Ctx = Pool;
    type Output = EmbeddingRecord;

    fn name(&self) -> &'static str {
        "embedding"
    }
    fn shape(&self) -> Shape {
        Shape::Batched
    }
    fn needs(&self) -> Needs {
        Needs { mesh: true, ..Needs::default() }
    }
    fn params(&self, _: &BuildOptions) -> EmbeddingParams {
        EmbeddingParams { algorithm: EMBED_ALGORITHM }
    }
    /// Chooses the model and opens one session first: a missing runtime or a bad model is one
    /// error, not one per object. Then the model becomes the database's.
    fn prepare(&self, store: &Store, opts: &BuildOptions) -> Result<Pool, StageError> {
        let source = match &opts.model {
            Some(path) => ModelSource::from_file(path)?,
            None => ModelSource::of_database(&store.read()?)?,
        };
        let first = Embedder::new(source.open()?);
        set_model(store, &source)?;
        Ok(Pool { source, idle: Mutex::new(vec![first]) })
    }
    fn keys(&self, r: &ReadTx) -> Result<Vec<String>, StoreError> {
        Ok(r.embeddings()?.into_iter().map(|(k, _)| k).collect())
    }
    fn stored(
        &self,
        r: &ReadTx,
        key: &str,
    ) -> Result<Option<Provenance<EmbeddingParams>>, StoreError> {
        Ok(r.embedding(key)?.map(|e| Provenance {
            content_hash: e.content_hash,
            params: EmbeddingParams { algorithm: EMBED_ALGORITHM },
            upstream: e.model_id.into_bytes(),
        }))
    }
    /// Always ready (it needs only the mesh); the record must come from the database's model.
    fn upstream(&self, r: &ReadTx, _: &ObjectRecord) -> Result<Option<Vec<u8>>, StoreError> {
        Ok(Some(database_model_id(r)?.into_bytes()))
    }
    fn compute(
        &self,
        pool: &Pool,
        _: &EmbeddingParams,
        input: &Inputs<'_>,
    ) -> Result<EmbeddingRecord, StageError> {
        let mesh = input.mesh()?;
        pool.run(|e| embedding_record(e, mesh, input.content_hash))?
    }
    fn put(
        &self,
        tx: &mut WriteTx<'_>,
        key: &str,
        out: &EmbeddingRecord,
    ) -> Result<(), StoreError> {
        tx.put_embedding(key, out)
    }
}

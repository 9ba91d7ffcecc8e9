//! The index stage (DESIGN 2.6): the PCA over every object's pooled CNN
//! features, the 100-d embeddings it gives, and the HNSW index over them, all written in one
//! transaction so the index always covers exactly the embeddings committed with it.
//!
//! [`refresh`] brings the index up to date inside a caller's transaction:
//!
//! - **Refit** (PCA fitted on every eligible object in key order, every embedding re-projected,
//!   the index rebuilt) when there is no index yet, the database's model changed, the dataset
//!   has at least doubled since the last fit, the pooled-feature length changed, or the caller
//!   asks (`build --refit-pca`).
//! - Otherwise **grow**: objects without a current projection are projected with the stored PCA
//!   and inserted. If an indexed object was removed or re-imported, the graph is rebuilt from
//!   the stored embeddings (HNSW cannot delete), with the same PCA.
//!
//! Eligible objects are those whose embedding record was made by the database's model from the
//! object's current content. Shard files skip this stage: `merge` runs it once all shards are in,
//! so a sharded build fits the same PCA as a single one.

use std::collections::{BTreeMap, HashSet};

use crate::embed::EMBED_DIM;
use crate::embed::hnsw::{Index, IndexParams};
use crate::embed::pca::Pca;
use crate::records::v1::{EmbeddingRecord, SimilarityIndexRecord};
use crate::store::{ReadTx, Store, StoreError, WriteTx};

use super::embedding::ModelSource;
use crate::pipeline::options::BuildOptions;
use crate::pipeline::options::SHARD_KEY;
use crate::pipeline::stage::{AnyStage, BuildReport, CrossCheck, Pass, StageCounts, StageError};

/// What [`refresh`] did.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct RefreshReport {
    /// The PCA was (re)fitted.
    pub fitted: bool,
    /// Embeddings (re)projected.
    pub projected: usize,
    /// Objects in the index afterwards.
    pub indexed: usize,
    /// The graph was rebuilt from scratch.
    pub rebuilt: bool,
    /// Nothing changed.
    pub unchanged: bool,
}

/// Why the index could not be brought up to date.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum IndexStageError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error(
        "the stored similarity index is damaged ({0}); run `dexnet build --refit-pca` to rebuild it"
    )]
    Damaged(String),
    #[error("cannot fit the PCA: {0}")]
    Pca(String),
    #[error("cannot build the HNSW index: {0}")]
    Hnsw(String),
}

fn is_finite(v: &[f32]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Brings the index up to date in `tx` (see the module docs). `model_id` is the database's model.
pub fn refresh(
    tx: &mut WriteTx<'_>,
    model: &ModelSource,
    force_refit: bool,
) -> Result<RefreshReport, IndexStageError> {
    // Eligible embeddings, in key order.
    let mut eligible: BTreeMap<String, EmbeddingRecord> = BTreeMap::new();
    for (key, rec) in tx.embeddings()? {
        let Ok(rec) = rec else { continue }; // `check` reports damaged records
        let current = tx.object(&key)?.is_some_and(|o| o.content_hash == rec.content_hash);
        if current && rec.model_id == model.id && !rec.pooled.is_empty() && is_finite(&rec.pooled) {
            eligible.insert(key, rec);
        }
    }
    let old = tx.similarity().map_err(|e| IndexStageError::Damaged(e.to_string()))?;
    let mut report = RefreshReport::default();
    if eligible.is_empty() {
        report.unchanged = old.is_none();
        if old.is_some() {
            tx.put_similarity(None)?;
        }
        return Ok(report);
    }
    let dim_in = eligible.values().next().map_or(0, |e| e.pooled.len());
    eligible.retain(|_, e| e.pooled.len() == dim_in);
    let n = eligible.len();

    let old_pca = match &old {
        Some(s) => {
            Some(Pca::from_bytes(&s.pca).map_err(|e| IndexStageError::Damaged(e.to_string()))?)
        }
        None => None,
    };
    let refit = force_refit
        || match (&old, &old_pca) {
            (Some(s), Some(p)) => {
                s.model_id != model.id || p.dim_in != dim_in || n >= 2 * s.fitted_on.max(1) as usize
            }
            _ => true,
        };
    let (pca, fitted_on) = if refit {
        let rows: Vec<f32> = eligible.values().flat_map(|e| e.pooled.iter().copied()).collect();
        let pca =
            Pca::fit(&rows, dim_in, EMBED_DIM).map_err(|e| IndexStageError::Pca(e.to_string()))?;
        report.fitted = true;
        (pca, n as u32)
    } else {
        (
            old_pca.expect("refit is false only with a stored PCA"),
            old.as_ref().map_or(0, |s| s.fitted_on),
        )
    };
    let pca_id = pca.id();

    // Project what is not projected with this PCA.
    for (key, e) in eligible.iter_mut() {
        if e.pca_id.as_deref() != Some(pca_id.as_str()) || e.embedding.len() != EMBED_DIM {
            e.embedding =
                pca.project(&e.pooled).map_err(|err| IndexStageError::Pca(err.to_string()))?;
            e.pca_id = Some(pca_id.clone());
            tx.put_embedding(key, e)?;
            report.projected += 1;
        }
    }

    // Grow the old graph when every item in it is still current; otherwise build anew.
    let params = IndexParams::default();
    let reusable = match (&old, refit) {
        (Some(s), false) => {
            let unchanged = s.keys.iter().all(|k| eligible.contains_key(k))
                && s.keys.len() == s.keys.iter().collect::<HashSet<_>>().len();
            if unchanged {
                let idx = Index::from_bytes(&s.hnsw)
                    .map_err(|e| IndexStageError::Damaged(e.to_string()))?;
                let same = idx.len() == s.keys.len()
                    && s.keys.iter().enumerate().all(|(i, k)| {
                        idx.vector(i as u64) == Some(eligible[k].embedding.as_slice())
                    });
                same.then_some((idx, s.keys.clone()))
            } else {
                None
            }
        }
        _ => None,
    };
    let (mut index, mut keys, rebuilt) = match reusable {
        Some((idx, keys)) => (idx, keys, false),
        None => (
            Index::try_new(EMBED_DIM, params).map_err(|e| IndexStageError::Hnsw(e.to_string()))?,
            Vec::new(),
            true,
        ),
    };
    let have: HashSet<&String> = keys.iter().collect();
    let new: Vec<String> = eligible.keys().filter(|k| !have.contains(k)).cloned().collect();
    if new.is_empty() && !rebuilt && report.projected == 0 && !report.fitted {
        report.unchanged = true;
        report.indexed = keys.len();
        return Ok(report);
    }
    let items: Vec<(u64, Vec<f32>)> = new
        .iter()
        .enumerate()
        .map(|(i, k)| ((keys.len() + i) as u64, eligible[k].embedding.clone()))
        .collect();
    index.insert_batch(&items).map_err(|e| IndexStageError::Hnsw(e.to_string()))?;
    keys.extend(new);
    report.rebuilt = rebuilt;
    report.indexed = keys.len();
    let rec = SimilarityIndexRecord {
        model_id: model.id.clone(),
        model_name: model.name.clone(),
        pca_id,
        pca: pca.to_bytes(),
        fitted_on,
        keys,
        hnsw: index.to_bytes(),
    };
    tx.put_similarity(Some(&rec))?;
    Ok(report)
}

/// Runs [`refresh`] in its own transaction, committing only when something changed.
pub fn refresh_store(store: &Store, force_refit: bool) -> Result<RefreshReport, IndexStageError> {
    let model = ModelSource::of_database(&store.read()?)?;
    let mut tx = store.write()?;
    let report = refresh(&mut tx, &model, force_refit)?;
    if !report.unchanged {
        tx.commit()?;
    }
    Ok(report)
}

/// The index stage's run: nothing per batch; the refresh once every object is in.
struct IndexPass {
    refit: bool,
}

impl Pass for IndexPass {
    fn batch(
        &mut self,
        _: &Store,
        _: &[(String, [u8; 32])],
        _: &mut BuildReport,
    ) -> Result<(), StoreError> {
        Ok(())
    }

    fn finish(
        self: Box<Self>,
        store: &Store,
        complete: bool,
        report: &mut BuildReport,
    ) -> Result<(), StoreError> {
        if !complete || store.read()?.meta_str(SHARD_KEY)?.is_some() {
            return Ok(());
        }
        match refresh_store(store, self.refit) {
            Ok(r) => report.stages.push(StageCounts {
                stage: "index",
                computed: usize::from(!r.unchanged),
                up_to_date: usize::from(r.unchanged),
                waiting: 0,
            }),
            Err(IndexStageError::Store(e)) => return Err(e),
            Err(e) => report.errors.push(("index", StageError::Index(e.to_string()))),
        }
        Ok(())
    }
}

/// The index stage: over the whole dataset, not per object. Shard files leave it to `merge`.
pub struct IndexStage;

impl AnyStage for IndexStage {
    fn name(&self) -> &'static str {
        "index"
    }
    /// Rebuilt from the embeddings whenever they change (after every merge too), so shards need
    /// not agree on anything here.
    fn params_json(&self, _: &BuildOptions) -> Option<serde_json::Value> {
        None
    }
    fn begin<'a>(
        &'a self,
        _: &Store,
        opts: &'a BuildOptions,
    ) -> Result<Box<dyn Pass + 'a>, StageError> {
        Ok(Box::new(IndexPass { refit: opts.refit_pca }))
    }
    /// `check` verifies the index against the embeddings itself (`check::similarity`).
    fn cross_check(
        &self,
        _: &ReadTx,
        _: Option<&serde_json::Value>,
    ) -> Result<CrossCheck, StoreError> {
        Ok(CrossCheck::default())
    }
}

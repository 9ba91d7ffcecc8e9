//! `dexnet stats`: what a user asks of a big dataset at a glance, from one snapshot: objects per
//! dataset and category, how many have each stage, grasps and labelled grasps, the P_F
//! distribution, the bytes each table takes, the schema version and the last generation.

use std::collections::BTreeMap;

use crate::store::{ReadTx, StoreError};

/// Minimum, quartiles and maximum.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Quartiles {
    pub min: f64,
    pub q1: f64,
    pub median: f64,
    pub q3: f64,
    pub max: f64,
}

impl Quartiles {
    /// Of `v` (sorted here), by linear interpolation between order statistics (numpy's
    /// default); `None` for no values.
    pub fn of(v: &mut [f64]) -> Option<Quartiles> {
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let at = |q: f64| {
            let x = q * (v.len() - 1) as f64;
            let (i, f) = (x.floor() as usize, x - x.floor());
            if i + 1 < v.len() { v[i] + f * (v[i + 1] - v[i]) } else { v[i] }
        };
        Some(Quartiles {
            min: v[0],
            q1: at(0.25),
            median: at(0.5),
            q3: at(0.75),
            max: v[v.len() - 1],
        })
    }
}

/// The dataset at a glance.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Stats {
    pub schema_version: u32,
    pub generation: u64,
    pub objects: usize,
    pub by_dataset: BTreeMap<String, usize>,
    /// Objects per category (`"-"` for none).
    pub by_category: BTreeMap<String, usize>,
    /// Objects that have each stage, in build order (`mesh` first).
    pub stages: Vec<(&'static str, usize)>,
    pub grasps: usize,
    pub labelled_grasps: usize,
    /// Over every labelled grasp.
    pub pf: Option<Quartiles>,
    /// Over every labelled object's best grasp.
    pub best_pf: Option<Quartiles>,
    /// Bytes per table, in `tables::ALL` order: the stored records' bytes, summed from the
    /// summaries for the per-object tables; with `exact`, what each table takes in the file
    /// (redb's page accounting: values larger than a page take a power-of-two run of pages),
    /// which reads every page.
    pub tables: Vec<(&'static str, u64)>,
    /// The CNN model the database embeds with (the one its embeddings and index were made with).
    pub embedding_model: EmbeddingModel,
}

/// Which CNN model a database uses.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct EmbeddingModel {
    pub name: String,
    pub id: String,
    /// Whether it is the model new databases get (`embed::model::SHIPPED_MODEL_NAME`).
    pub default: bool,
}

/// The per-object tables and the summary stage whose record each holds.
const RECORD_TABLES: [(&str, &str); 6] = [
    ("meshes", "mesh"),
    ("sdf", "sdf"),
    ("grasps", "grasps"),
    ("features", "features"),
    ("approaches", "approaches"),
    ("embeddings", "embedding"),
];

impl Stats {
    /// The `stats --json` document (the viewer's `/api/stats` too), with the file's size.
    pub fn document(&self, file_bytes: u64) -> serde_json::Value {
        use serde_json::json;
        let mut doc = serde_json::to_value(self).unwrap_or_else(|_| json!({}));
        doc["stages"] = json!(
            self.stages
                .iter()
                .map(|(k, v)| (k.to_string(), json!(v)))
                .collect::<serde_json::Map<_, _>>()
        );
        doc["tables"] = json!(
            self.tables
                .iter()
                .map(|(k, v)| (k.to_string(), json!(v)))
                .collect::<serde_json::Map<_, _>>()
        );
        doc["file_bytes"] = json!(file_bytes);
        doc
    }
}

pub fn stats(r: &ReadTx, exact: bool) -> Result<Stats, StoreError> {
    let meta = r.meta()?;
    let objects = r.objects()?;
    let mut by_dataset = BTreeMap::new();
    let mut by_category = BTreeMap::new();
    let mut stage_counts: BTreeMap<&'static str, usize> = BTreeMap::new();
    let (mut grasps, mut pf, mut best) = (0usize, Vec::new(), Vec::new());
    let mut record_bytes = [0u64; RECORD_TABLES.len()];
    // Both tables are keyed by the object key: walk them side by side, one pass each.
    let summaries = r.summary_records()?;
    let mut next = summaries.into_iter().peekable();
    for o in &objects {
        *by_dataset.entry(o.dataset.clone()).or_default() += 1;
        *by_category.entry(o.category.clone().unwrap_or_else(|| "-".into())).or_default() += 1;
        while next.next_if(|(k, _)| k.as_str() < o.key.as_str()).is_some() {}
        let rec = next.next_if(|(k, _)| *k == o.key).map(|(_, r)| r).unwrap_or_default();
        for (i, (_, stage)) in RECORD_TABLES.iter().enumerate() {
            record_bytes[i] += rec.bytes_of(stage);
        }
        let s = crate::store::ObjectSummary::of(&rec);
        for st in &s.stages {
            *stage_counts.entry(st).or_default() += 1;
        }
        grasps += s.grasps.unwrap_or(0);
        best.extend(s.best_pf);
        pf.extend(rec.pf);
    }
    // A model the file names but does not hold is `check`'s to report; stats still answers.
    let embedding_model = match super::stages::embedding::ModelSource::of_database(r) {
        Ok(m) => EmbeddingModel { default: m.is_default(), name: m.name, id: m.id },
        Err(_) => EmbeddingModel {
            name: "(missing from the file: run `dexnet check`)".into(),
            id: super::stages::embedding::database_model_id(r).unwrap_or_default(),
            default: false,
        },
    };
    let order = std::iter::once("mesh").chain(super::stages::names());
    let stages = order.map(|s| (s, stage_counts.get(s).copied().unwrap_or(0))).collect();
    Ok(Stats {
        schema_version: meta.schema_version,
        generation: meta.generation,
        objects: objects.len(),
        by_dataset,
        by_category,
        stages,
        grasps,
        labelled_grasps: pf.len(),
        pf: Quartiles::of(&mut pf),
        best_pf: Quartiles::of(&mut best),
        tables: if exact {
            r.table_bytes()?
        } else {
            let small = r.table_bytes_except(&RECORD_TABLES.map(|t| t.0))?;
            small
                .into_iter()
                .map(|(t, b)| match RECORD_TABLES.iter().position(|r| r.0 == t) {
                    Some(i) => (t, record_bytes[i]),
                    None => (t, b),
                })
                .collect()
        },
        embedding_model,
    })
}

#[cfg(test)]
mod tests {
    use super::Quartiles;

    #[test]
    fn quartiles_match_numpy() {
        // numpy.percentile([3, 1, 4, 1, 5, 9, 2, 6], [0, 25, 50, 75, 100]) = 1, 1.75, 3.5, 5.25, 9
        let q = Quartiles::of(&mut [3.0, 1.0, 4.0, 1.0, 5.0, 9.0, 2.0, 6.0]).unwrap();
        assert_eq!((q.min, q.q1, q.median, q.q3, q.max), (1.0, 1.75, 3.5, 5.25, 9.0));
        assert!(Quartiles::of(&mut []).is_none());
        let one = Quartiles::of(&mut [0.5]).unwrap();
        assert_eq!((one.min, one.median, one.max), (0.5, 0.5, 0.5));
    }
}

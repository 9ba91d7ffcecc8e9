//! The import job: discover files, parse and preprocess them in parallel, and commit each object
//! in its own write transaction, in a deterministic order.

use std::collections::HashMap;
use std::path::PathBuf;

use rayon::prelude::*;

use super::Progress;
use super::discover::{self, Candidate, DiscoverOptions, Layout, Rejected};
use crate::mesh::import::{self, Format};
use crate::mesh::preprocess;
use crate::records::v1::{MeshRecord, MeshStats, ObjectRecord};
use crate::store::{Store, StoreError};

/// Files larger than this are refused before reading them.
pub const MAX_FILE_BYTES: u64 = 8 << 30;

#[derive(Clone, Debug)]
pub struct ImportOptions {
    pub layout: Layout,
    pub discover: DiscoverOptions,
    /// Replace an object whose key exists with different content (or the same file imported
    /// with another `--scanned`, which changes its scale).
    pub replace: bool,
    /// Leave out a file whose bytes an object under another key already has (it is reported
    /// either way).
    pub skip_duplicates: bool,
}

/// What an import did.
#[derive(Debug, Default)]
pub struct ImportReport {
    /// Keys created or replaced, in import order.
    pub imported: Vec<String>,
    pub unchanged: Vec<String>,
    /// Keys whose category changed (same content): `(key, old, new)`.
    pub relabelled: Vec<(String, Option<String>, String)>,
    /// Files with the same bytes as an object already stored under another key (imported
    /// unless `skip_duplicates`): `(path, its key, the first key with those bytes)`.
    pub duplicates: Vec<(PathBuf, String, String)>,
    pub failed: Vec<Rejected>,
    /// Non-mesh files skipped in the folders walked, by extension.
    pub skipped: std::collections::BTreeMap<String, usize>,
}

/// What the database already holds under a key.
struct Existing {
    hash: [u8; 32],
    category: Option<String>,
    scanned: bool,
}

enum Outcome {
    Unchanged(String),
    /// Same content, another category.
    Relabel(String, String),
    /// The record and the encoded mesh.
    Ready(Box<(ObjectRecord, Vec<u8>)>),
    Failed(Rejected),
}

/// Imports `paths` into `store`. Bad files are reported in the result and skipped; only a
/// failure of the database itself is an `Err`.
pub fn run(
    store: &Store,
    paths: &[PathBuf],
    opts: &ImportOptions,
    progress: &dyn Progress,
) -> Result<ImportReport, StoreError> {
    let found = discover::discover(paths, opts.layout, &opts.discover);
    let mut report =
        ImportReport { failed: found.rejected, skipped: found.skipped, ..Default::default() };
    // The first key (by write generation) that holds each content.
    let mut first: HashMap<[u8; 32], (u64, String)> = HashMap::new();
    let existing: HashMap<String, Existing> = {
        let r = store.read()?;
        r.objects()?
            .into_iter()
            .map(|o| {
                let e = first.entry(o.content_hash).or_insert((o.generation, o.key.clone()));
                if o.generation < e.0 {
                    *e = (o.generation, o.key.clone());
                }
                let e = Existing { hash: o.content_hash, category: o.category, scanned: o.scanned };
                (o.key, e)
            })
            .collect()
    };
    let mut by_hash: HashMap<[u8; 32], String> =
        first.into_iter().map(|(h, (_, k))| (h, k)).collect();
    progress.start("importing", found.candidates.len() as u64);
    // Work in batches so memory stays bounded by a few meshes per thread, while every commit
    // still happens in discovery order.
    let batch = 4 * rayon::current_num_threads().max(1);
    for chunk in found.candidates.chunks(batch) {
        let outcomes: Vec<Outcome> =
            chunk.par_iter().map(|c| prepare(c, existing.get(&c.key), opts.replace)).collect();
        for o in outcomes {
            match o {
                Outcome::Unchanged(k) => report.unchanged.push(k),
                Outcome::Failed(r) => report.failed.push(r),
                Outcome::Relabel(key, category) => {
                    let mut tx = store.write()?;
                    let Some(mut rec) = tx.object(&key)? else { continue };
                    let old = rec.category.replace(category.clone());
                    tx.put_object_record(&rec)?;
                    tx.commit()?;
                    report.relabelled.push((key, old, category));
                }
                Outcome::Ready(b) => {
                    let (mut rec, mesh) = *b;
                    // The same bytes under another key (stored, or earlier in this import):
                    // reported, and imported unless asked not to (datasets repeat models).
                    if let Some(first) = by_hash.get(&rec.content_hash)
                        && *first != rec.key
                    {
                        let path = rec.source_path.clone().into();
                        report.duplicates.push((path, rec.key.clone(), first.clone()));
                        if opts.skip_duplicates {
                            progress.advance(1);
                            continue;
                        }
                    }
                    by_hash.entry(rec.content_hash).or_insert_with(|| rec.key.clone());
                    let mut tx = store.write()?;
                    rec.generation = tx.generation();
                    tx.put_object_encoded(&rec, &mesh)?;
                    // A replaced object leaves the similarity index in the same transaction.
                    if existing.contains_key(&rec.key) && tx.similarity()?.is_some() {
                        let model =
                            super::stages::embedding::ModelSource::of_database(&store.read()?)?;
                        super::stages::index::refresh(&mut tx, &model, false).map_err(
                            |e| match e {
                                super::stages::index::IndexStageError::Store(e) => e,
                                other => StoreError::corrupt(
                                    "similarity",
                                    crate::store::tables::SIMILARITY_KEY,
                                    other,
                                ),
                            },
                        )?;
                    }
                    tx.commit()?;
                    report.imported.push(rec.key);
                }
            }
            progress.advance(1);
        }
    }
    progress.finish();
    Ok(report)
}

fn prepare(c: &Candidate, existing: Option<&Existing>, replace: bool) -> Outcome {
    let fail = |error: String| Outcome::Failed(Rejected { path: c.path.clone(), error });
    if super::discover::is_urdf(&c.path) {
        return match super::urdf::load(&c.path, MAX_FILE_BYTES) {
            // The hash covers the URDF and every mesh it names.
            Ok(l) => {
                finish(c, existing, replace, blake3::hash(&l.bytes).into(), || Ok(l.mesh), "urdf")
            }
            Err(e) => fail(e),
        };
    }
    let Some(format) = Format::from_path(&c.path) else {
        return fail("not a mesh file (expected .obj, .off, .ply, .stl or .wrl)".into());
    };
    match std::fs::metadata(&c.path) {
        Ok(m) if m.is_dir() => return fail("is a directory, not a mesh file".into()),
        Ok(m) if m.len() > MAX_FILE_BYTES => {
            return fail(format!("the file is larger than {} GiB", MAX_FILE_BYTES >> 30));
        }
        Ok(_) => {}
        Err(e) => return fail(format!("cannot read it: {e}")),
    }
    let bytes = match std::fs::read(&c.path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::PermissionDenied => {
            return fail("cannot read it: permission denied".into());
        }
        Err(e) => return fail(format!("cannot read it: {e}")),
    };
    let hash: [u8; 32] = blake3::hash(&bytes).into();
    finish(
        c,
        existing,
        replace,
        hash,
        move || import::parse(&bytes, format).map_err(|e| e.to_string()),
        format.name(),
    )
}

/// The rest of [`prepare`] once the content hash is known: compare with what is stored, then
/// parse (only when needed), preprocess and encode.
fn finish(
    c: &Candidate,
    existing: Option<&Existing>,
    replace: bool,
    hash: [u8; 32],
    parse: impl FnOnce() -> Result<crate::mesh::TriMesh, String>,
    format_name: &str,
) -> Outcome {
    let fail = |error: String| Outcome::Failed(Rejected { path: c.path.clone(), error });
    match existing {
        // The same file with another --scanned is another mesh (its scale changes).
        Some(e) if e.hash == hash && e.scanned != c.scanned && !replace => {
            return fail(format!(
                "object {} was imported {} --scanned, and {} it is rescaled differently; pass --replace to re-import it (its stages are recomputed)",
                c.key,
                if e.scanned { "with" } else { "without" },
                if c.scanned { "with" } else { "without" },
            ));
        }
        Some(e) if e.hash == hash && e.scanned == c.scanned => {
            return match &c.category {
                Some(cat) if e.category.as_ref() != Some(cat) => {
                    Outcome::Relabel(c.key.clone(), cat.clone())
                }
                _ => Outcome::Unchanged(c.key.clone()),
            };
        }
        Some(e) if e.hash != hash && !replace => {
            return fail(format!(
                "object {} already exists with different content; pass --replace to overwrite it",
                c.key
            ));
        }
        _ => {}
    }
    let parsed = match parse() {
        Ok(m) => m,
        Err(e) => return fail(e),
    };
    let can = match preprocess::canonicalize(&parsed, c.scanned) {
        Ok(can) => can,
        Err(e) => return fail(e.to_string()),
    };
    let (source_vertices, source_faces) = (parsed.vertices.len() as u64, parsed.faces.len() as u64);
    // The parsed mesh is as large as the canonical one; free it before the record is encoded.
    drop(parsed);
    let b = can.bbox;
    let stats = MeshStats {
        source_vertices,
        source_faces,
        vertices: can.mesh.vertices.len() as u64,
        faces: can.mesh.faces.len() as u64,
        degenerate_faces: can.clean.degenerate_faces as u64,
        merged_vertices: can.clean.merged_vertices as u64,
        unreferenced_vertices: can.clean.unreferenced_vertices as u64,
        flipped_orientation: can.flipped_orientation,
        watertight: can.watertight,
        bbox_min: [b.min.x, b.min.y, b.min.z],
        bbox_max: [b.max.x, b.max.y, b.max.z],
        area: can.area,
        volume: can.volume,
    };
    let mut m = [0.0; 16];
    for r in 0..4 {
        for col in 0..4 {
            m[r * 4 + col] = can.obj_from_file[(r, col)];
        }
    }
    let rec = ObjectRecord {
        key: c.key.clone(),
        dataset: c.dataset.clone(),
        category: c.category.clone(),
        split: c.split.clone(),
        scanned: c.scanned,
        source_path: c.path.display().to_string(),
        source_format: format_name.into(),
        content_hash: hash,
        generation: 0,
        obj_from_file: m,
        scale: can.scale,
        stats,
    };
    Outcome::Ready(Box::new((rec, MeshRecord::from_mesh(&can.mesh).encode())))
}

//! Finding mesh files and naming them: the dataset layouts of `dexnet import`.
//!
//! - `flat`: every mesh file under the folder; key `<folder>/<relative path without extension>`.
//! - `psb` / `shrec`: `PSB_<id>.off`, `M<id>.off` or `m<id>.off` files anywhere under the folder,
//!   categories from a PSB-format `.cla` class file; key `psb/<id>` (`shrec/<id>`).
//! - `modelnet`: `<class>/<split>/<class>_NNNN.off`; key `modelnet/<class>_NNNN`.
//! - `ycb`: `<name>/google_16k/textured.obj`, else a mesh in `tsdf/` or `poisson/`; key
//!   `ycb/<name>`, always scanned.
//! - `urdf`: every `.urdf` under the folder, imported as the mesh its visual geometry names at
//!   its scale (`pipeline::urdf`), metric (never rescaled); key `<folder>/<relative path without
//!   extension>`.
//! - `manifest`: the rows of a table (`--manifest FILE.tsv|.csv`, tab or comma separated, with
//!   a header): a `file` (or `path`) column relative to the table, and optional `key`,
//!   `category`, `scanned` (yes/no) and `dataset` (or `source`) columns; the key defaults to the
//!   path without extension, the dataset to its first folder. A row naming a `.urdf` imports it
//!   as the `urdf` layout does. The manifests of `../shared/corpus` and `tools/gather_corpus.sh`
//!   are such tables.
//! - `auto`: recognises psb, shrec, modelnet and ycb in a folder, takes a folder with mesh files
//!   as `flat`, and otherwise looks at each subfolder in turn.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::mesh::import::Format;

/// The layouts `--layout` accepts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layout {
    Auto,
    Flat,
    Psb,
    Shrec,
    Modelnet,
    Ycb,
    Urdf,
    /// The rows of [`DiscoverOptions::manifest`]; paths given beside it are refused.
    Manifest,
}

impl Layout {
    pub fn name(self) -> &'static str {
        match self {
            Layout::Auto => "auto",
            Layout::Flat => "flat",
            Layout::Psb => "psb",
            Layout::Shrec => "shrec",
            Layout::Modelnet => "modelnet",
            Layout::Ycb => "ycb",
            Layout::Urdf => "urdf",
            Layout::Manifest => "manifest",
        }
    }
}

/// One file to import, with the names its layout gives it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Candidate {
    pub path: PathBuf,
    pub key: String,
    pub dataset: String,
    pub category: Option<String>,
    pub split: Option<String>,
    pub scanned: bool,
}

/// A path that cannot be imported, with the reason.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Rejected {
    pub path: PathBuf,
    pub error: String,
}

/// Options that apply to every discovered file.
#[derive(Clone, Debug, Default)]
pub struct DiscoverOptions {
    /// A class file overriding (or supplying) the `.cla` found in a PSB/SHREC folder.
    pub classes: Option<PathBuf>,
    pub category: Option<String>,
    pub scanned: bool,
    /// The table of `--layout manifest`.
    pub manifest: Option<PathBuf>,
}

/// The result of looking at the paths given on the command line.
#[derive(Debug, Default)]
pub struct Discovery {
    pub candidates: Vec<Candidate>,
    pub rejected: Vec<Rejected>,
    /// Files in the folders walked that are not meshes (textures, materials, notes), by
    /// lowercase extension (`""` for none). Class files are not counted: they were read.
    pub skipped: BTreeMap<String, usize>,
}

/// Walks `paths` (files or folders) under `layout`. Two files that would get the same key are
/// both kept out of the import, and each is reported.
pub fn discover(paths: &[PathBuf], layout: Layout, opts: &DiscoverOptions) -> Discovery {
    let mut d = Discovery::default();
    let classes = match &opts.classes {
        Some(p) => match read_classes(p) {
            Ok(c) => Some(c),
            Err(e) => {
                d.rejected.push(Rejected { path: p.clone(), error: e });
                return d;
            }
        },
        None => None,
    };
    if layout == Layout::Manifest || opts.manifest.is_some() {
        match &opts.manifest {
            Some(m) => read_manifest(m, &mut d),
            None => d.rejected.push(Rejected {
                path: PathBuf::from("--layout manifest"),
                error: "give the table with --manifest FILE.tsv".into(),
            }),
        }
        for p in paths {
            d.rejected.push(Rejected {
                path: p.clone(),
                error: "with --manifest, the table names the files; give no paths beside it".into(),
            });
        }
    }
    for path in paths.iter().filter(|_| layout != Layout::Manifest && opts.manifest.is_none()) {
        let meta = match std::fs::metadata(path) {
            Ok(m) => m,
            Err(e) => {
                d.rejected.push(Rejected {
                    path: path.clone(),
                    error: format!("cannot read it: {}", io_reason(&e)),
                });
                continue;
            }
        };
        if meta.is_dir() {
            walk_root(path, layout, classes.as_ref(), &mut d);
        } else if is_urdf(path) {
            let parent =
                path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
            let stem =
                path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            d.candidates.push(Candidate {
                path: path.clone(),
                key: format!("{}/{stem}", dir_name(parent)),
                dataset: dir_name(parent),
                category: None,
                split: None,
                scanned: true,
            });
        } else {
            single_file(path, layout, classes.as_ref(), &mut d);
        }
    }
    for c in d.candidates.iter_mut() {
        if let Some(cat) = &opts.category {
            c.category = Some(cat.clone());
        }
        c.scanned |= opts.scanned;
    }
    // Files that differ only by extension (`cube.obj`, `cube.off`) keep it in their keys; any
    // other collision inside one import is refused rather than letting one file shadow another.
    let mut by_key: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for (i, c) in d.candidates.iter().enumerate() {
        by_key.entry(c.key.clone()).or_default().push(i);
    }
    let mut drop = vec![false; d.candidates.len()];
    for (key, idx) in by_key.iter().filter(|(_, v)| v.len() > 1) {
        let with_ext: Vec<Option<String>> = idx
            .iter()
            .map(|&i| {
                let ext = d.candidates[i].path.extension()?.to_str()?.to_ascii_lowercase();
                Some(format!("{key}.{ext}"))
            })
            .collect();
        let distinct: std::collections::BTreeSet<&String> = with_ext.iter().flatten().collect();
        if distinct.len() == idx.len() && !distinct.iter().any(|k| by_key.contains_key(k.as_str()))
        {
            for (&i, k) in idx.iter().zip(with_ext) {
                d.candidates[i].key = k.unwrap_or_default();
            }
            continue;
        }
        for &i in idx {
            drop[i] = true;
            let others: Vec<String> = idx
                .iter()
                .filter(|&&j| j != i)
                .map(|&j| d.candidates[j].path.display().to_string())
                .collect();
            d.rejected.push(Rejected {
                path: d.candidates[i].path.clone(),
                error: format!(
                    "key {key:?} is also the key of {}; import them separately",
                    others.join(", ")
                ),
            });
        }
    }
    let mut keep = drop.iter().map(|d| !d);
    d.candidates.retain(|_| keep.next().unwrap_or(true));
    d
}

fn io_reason(e: &std::io::Error) -> String {
    match e.kind() {
        std::io::ErrorKind::NotFound => "no such file or directory".into(),
        std::io::ErrorKind::PermissionDenied => "permission denied".into(),
        _ => e.to_string(),
    }
}

fn dir_name(path: &Path) -> String {
    let abs = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
    abs.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "mesh".into())
}

fn single_file(path: &Path, layout: Layout, classes: Option<&Classes>, d: &mut Discovery) {
    if Format::from_path(path).is_none() {
        d.rejected.push(Rejected {
            path: path.into(),
            error: "not a mesh file (expected .obj, .off, .ply, .stl or .wrl)".into(),
        });
        return;
    }
    let parent = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let stem = match path.file_stem().and_then(|s| s.to_str()) {
        Some(s) => s.to_string(),
        None => {
            d.rejected
                .push(Rejected { path: path.into(), error: "file name is not valid UTF-8".into() });
            return;
        }
    };
    // A file alone gets the key and category its folder would give it: a PSB-named file with a
    // class file in its folder or the one above (PSB's `models/`), or with --classes, is
    // `psb/<id>` in its class, as a folder import makes it.
    let cla_dir = [Some(parent), parent.parent()].into_iter().flatten().find(|dir| {
        std::fs::read_dir(dir).is_ok_and(|rd| {
            rd.flatten().any(|e| {
                e.path().extension().is_some_and(|x| x.eq_ignore_ascii_case("cla"))
                    && e.path().is_file()
            })
        })
    });
    let layout = match layout {
        Layout::Auto if psb_id(&stem).is_some() => match cla_dir {
            Some(dir) if dir_name(dir).eq_ignore_ascii_case("shrec") => Layout::Shrec,
            Some(_) => Layout::Psb,
            None if classes.is_some() => Layout::Psb,
            None => Layout::Auto,
        },
        l => l,
    };
    let mut category = None;
    let (dataset, key) = match layout {
        Layout::Psb | Layout::Shrec => match psb_id(&stem) {
            Some(id) => {
                let found;
                let classes = match classes {
                    Some(c) => Some(c),
                    None => {
                        found = cla_dir.and_then(|dir| folder_classes(dir, d));
                        found.as_ref()
                    }
                };
                category = classes.and_then(|c| c.get(id).cloned());
                (layout.name().to_string(), format!("{}/{id}", layout.name()))
            }
            None => (dir_name(parent), format!("{}/{stem}", dir_name(parent))),
        },
        _ => (dir_name(parent), format!("{}/{stem}", dir_name(parent))),
    };
    d.candidates.push(Candidate {
        path: path.into(),
        key,
        dataset,
        category,
        split: None,
        scanned: layout == Layout::Ycb,
    });
}

/// Sorted directory entries; unreadable entries are reported.
fn entries(dir: &Path, d: &mut Discovery) -> Vec<PathBuf> {
    let rd = match std::fs::read_dir(dir) {
        Ok(rd) => rd,
        Err(e) => {
            d.rejected.push(Rejected {
                path: dir.into(),
                error: format!("cannot list the folder: {}", io_reason(&e)),
            });
            return Vec::new();
        }
    };
    let mut v: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
    v.sort();
    v
}

fn is_mesh_name(p: &Path) -> bool {
    Format::from_path(p).is_some()
}

fn detect(dir: &Path, d: &mut Discovery) -> Option<Layout> {
    let items = entries(dir, d);
    let subdirs: Vec<&PathBuf> = items.iter().filter(|p| p.is_dir()).collect();
    if items
        .iter()
        .any(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("cla")) && p.is_file())
    {
        return Some(if dir_name(dir).eq_ignore_ascii_case("shrec") {
            Layout::Shrec
        } else {
            Layout::Psb
        });
    }
    let ycb_like =
        |s: &PathBuf| ["google_16k", "tsdf", "poisson"].iter().any(|m| s.join(m).is_dir());
    if !subdirs.is_empty() && subdirs.iter().any(|s| ycb_like(s)) {
        return Some(Layout::Ycb);
    }
    let modelnet_like = |s: &PathBuf| ["train", "test"].iter().any(|m| s.join(m).is_dir());
    if !subdirs.is_empty() && subdirs.iter().any(|s| modelnet_like(s)) {
        return Some(Layout::Modelnet);
    }
    if items.iter().any(|p| is_mesh_name(p)) {
        return Some(Layout::Flat);
    }
    None
}

fn walk_root(dir: &Path, layout: Layout, classes: Option<&Classes>, d: &mut Discovery) {
    match layout {
        Layout::Auto => match detect(dir, d) {
            Some(l) => walk_root(dir, l, classes, d),
            None => {
                let subdirs: Vec<PathBuf> =
                    entries(dir, d).into_iter().filter(|p| p.is_dir()).collect();
                if subdirs.is_empty() {
                    d.rejected.push(Rejected {
                        path: dir.into(),
                        error: "no mesh files in this folder".into(),
                    });
                }
                for s in subdirs {
                    walk_auto_child(&s, classes, d);
                }
            }
        },
        Layout::Flat => {
            let name = dir_name(dir);
            walk_flat(dir, dir, &name, d);
        }
        Layout::Psb | Layout::Shrec => walk_psb(dir, layout, classes, d),
        Layout::Modelnet => walk_modelnet(dir, d),
        Layout::Ycb => walk_ycb(dir, d),
        Layout::Urdf => {
            let name = dir_name(dir);
            walk_urdf(dir, dir, &name, d);
        }
        // Handled before any folder is walked.
        Layout::Manifest => {}
    }
}

/// Whether `p` names a URDF file.
pub fn is_urdf(p: &Path) -> bool {
    p.extension().is_some_and(|e| e.eq_ignore_ascii_case("urdf"))
}

fn walk_urdf(root: &Path, dir: &Path, dataset: &str, d: &mut Discovery) {
    for p in entries(dir, d) {
        if p.is_dir() {
            walk_urdf(root, &p, dataset, d);
        } else if is_urdf(&p) {
            match rel_key(root, &p) {
                Some(rel) => d.candidates.push(Candidate {
                    key: format!("{dataset}/{rel}"),
                    dataset: dataset.into(),
                    category: None,
                    split: None,
                    // A URDF gives the size the object is simulated at: kept.
                    scanned: true,
                    path: p,
                }),
                None => d
                    .rejected
                    .push(Rejected { path: p, error: "file name is not valid UTF-8".into() }),
            }
        }
    }
}

/// The rows of a manifest table (see the module docs).
fn read_manifest(table: &Path, d: &mut Discovery) {
    let reject = |d: &mut Discovery, error: String| {
        d.rejected.push(Rejected { path: table.to_path_buf(), error })
    };
    let text = match std::fs::read_to_string(table) {
        Ok(t) => t,
        Err(e) => return reject(d, format!("cannot read the manifest: {}", io_reason(&e))),
    };
    let sep =
        if table.extension().is_some_and(|e| e.eq_ignore_ascii_case("csv")) { ',' } else { '\t' };
    let mut lines =
        text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty() && !l.starts_with('#'));
    let Some((_, header)) = lines.next() else { return reject(d, "the manifest is empty".into()) };
    let cols: Vec<String> =
        split_row(header, sep).into_iter().map(|c| c.trim().to_ascii_lowercase()).collect();
    let col = |names: &[&str]| cols.iter().position(|c| names.contains(&c.as_str()));
    let Some(file_col) = col(&["file", "path"]) else {
        return reject(
            d,
            format!("the manifest's header has no file (or path) column: {}", cols.join(", ")),
        );
    };
    let (key_col, cat_col, scan_col, set_col) = (
        col(&["key"]),
        col(&["category", "class"]),
        col(&["scanned"]),
        col(&["dataset", "source"]),
    );
    let dir = table.parent().unwrap_or(Path::new("."));
    for (i, line) in lines {
        let row = split_row(line, sep);
        let get = |c: Option<usize>| {
            c.and_then(|c| row.get(c)).map(|s| s.trim()).filter(|s| !s.is_empty())
        };
        let at = |e: String| Rejected {
            path: table.to_path_buf(),
            error: format!("row {}: {e}", i + 1),
        };
        let Some(file) = get(Some(file_col)) else {
            d.rejected.push(at("no file".into()));
            continue;
        };
        let path = dir.join(file);
        if !is_urdf(&path) && Format::from_path(&path).is_none() {
            d.rejected.push(at(format!("{file} is not a mesh or URDF file")));
            continue;
        }
        let rel = Path::new(file).with_extension("");
        let key = match get(key_col) {
            Some(k) => k.to_string(),
            None => rel.to_string_lossy().replace('\\', "/"),
        };
        let dataset = get(set_col)
            .map(str::to_string)
            .unwrap_or_else(|| key.split('/').next().unwrap_or("manifest").to_string());
        let scanned = match get(scan_col).map(str::to_ascii_lowercase).as_deref() {
            None => is_urdf(&path),
            Some("yes" | "true" | "1") => true,
            Some("no" | "false" | "0") => false,
            Some(other) => {
                d.rejected.push(at(format!("scanned {other:?} is not yes or no")));
                continue;
            }
        };
        d.candidates.push(Candidate {
            path,
            key,
            dataset,
            category: get(cat_col).map(str::to_string),
            split: None,
            scanned,
        });
    }
}

/// One row's fields: split on `sep`, with CSV double quotes (`""` inside a quoted field).
fn split_row(line: &str, sep: char) -> Vec<String> {
    let mut out = vec![String::new()];
    let (mut quoted, mut chars) = (false, line.chars().peekable());
    while let Some(c) = chars.next() {
        match c {
            '"' if quoted && chars.peek() == Some(&'"') => {
                chars.next();
                if let Some(s) = out.last_mut() {
                    s.push('"');
                }
            }
            '"' => quoted = !quoted,
            c if c == sep && !quoted => out.push(String::new()),
            c => {
                if let Some(s) = out.last_mut() {
                    s.push(c)
                }
            }
        }
    }
    out
}

/// Below the top folder, `auto` stays quiet about folders without meshes (textures, docs).
fn walk_auto_child(dir: &Path, classes: Option<&Classes>, d: &mut Discovery) {
    match detect(dir, d) {
        Some(l) => walk_root(dir, l, classes, d),
        None => {
            for s in entries(dir, d).into_iter().filter(|p| p.is_dir()) {
                walk_auto_child(&s, classes, d);
            }
        }
    }
}

fn mesh_file_or_reject(p: &Path, d: &mut Discovery) -> bool {
    if !is_mesh_name(p) {
        let ext = p.extension().map(|e| e.to_string_lossy().to_ascii_lowercase());
        if p.is_file() && ext.as_deref() != Some("cla") {
            *d.skipped.entry(ext.unwrap_or_default()).or_default() += 1;
        }
        return false;
    }
    if p.is_dir() {
        d.rejected
            .push(Rejected { path: p.into(), error: "is a directory, not a mesh file".into() });
        return false;
    }
    true
}

fn rel_key(root: &Path, p: &Path) -> Option<String> {
    let rel = p.strip_prefix(root).ok()?.with_extension("");
    let parts: Option<Vec<&str>> = rel.components().map(|c| c.as_os_str().to_str()).collect();
    Some(parts?.join("/"))
}

fn walk_flat(root: &Path, dir: &Path, dataset: &str, d: &mut Discovery) {
    for p in entries(dir, d) {
        if p.is_dir() && !is_mesh_name(&p) {
            walk_flat(root, &p, dataset, d);
        } else if mesh_file_or_reject(&p, d) {
            match rel_key(root, &p) {
                Some(rel) => d.candidates.push(Candidate {
                    key: format!("{dataset}/{rel}"),
                    path: p,
                    dataset: dataset.into(),
                    category: None,
                    split: None,
                    scanned: false,
                }),
                None => d
                    .rejected
                    .push(Rejected { path: p, error: "file name is not valid UTF-8".into() }),
            }
        }
    }
}

/// The numeric id of `PSB_123`, `M123` or `m123`.
fn psb_id(stem: &str) -> Option<&str> {
    let digits = stem
        .strip_prefix("PSB_")
        .or_else(|| stem.strip_prefix('M'))
        .or_else(|| stem.strip_prefix('m'))?;
    (!digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit())).then_some(digits)
}

/// The class file in `dir`, read (a bad one is reported).
fn folder_classes(dir: &Path, d: &mut Discovery) -> Option<Classes> {
    let cla = entries(dir, d)
        .into_iter()
        .find(|p| p.is_file() && p.extension().is_some_and(|e| e.eq_ignore_ascii_case("cla")));
    match cla.map(|p| (read_classes(&p), p)) {
        Some((Ok(c), _)) => Some(c),
        Some((Err(e), p)) => {
            d.rejected.push(Rejected { path: p, error: e });
            None
        }
        None => None,
    }
}

fn walk_psb(dir: &Path, layout: Layout, classes: Option<&Classes>, d: &mut Discovery) {
    let found;
    let classes = match classes {
        Some(c) => Some(c),
        None => {
            found = folder_classes(dir, d);
            found.as_ref()
        }
    };
    let mut stack = vec![dir.to_path_buf()];
    while let Some(cur) = stack.pop() {
        for p in entries(&cur, d).into_iter().rev() {
            if p.is_dir() && !is_mesh_name(&p) {
                stack.push(p);
                continue;
            }
            if !mesh_file_or_reject(&p, d) {
                continue;
            }
            let stem = p.file_stem().and_then(|s| s.to_str()).unwrap_or_default();
            let Some(id) = psb_id(stem) else { continue };
            d.candidates.push(Candidate {
                key: format!("{}/{id}", layout.name()),
                category: classes.and_then(|c| c.get(id).cloned()),
                dataset: layout.name().into(),
                split: None,
                scanned: false,
                path: p.clone(),
            });
        }
    }
    d.candidates.sort_by(|a, b| a.path.cmp(&b.path));
}

fn walk_modelnet(dir: &Path, d: &mut Discovery) {
    for class_dir in entries(dir, d).into_iter().filter(|p| p.is_dir()) {
        let class = dir_name(&class_dir);
        for split_dir in entries(&class_dir, d).into_iter().filter(|p| p.is_dir()) {
            let split = dir_name(&split_dir);
            for p in entries(&split_dir, d) {
                if !mesh_file_or_reject(&p, d) {
                    continue;
                }
                let Some(stem) = p.file_stem().and_then(|s| s.to_str()).map(str::to_string) else {
                    d.rejected
                        .push(Rejected { path: p, error: "file name is not valid UTF-8".into() });
                    continue;
                };
                d.candidates.push(Candidate {
                    key: format!("modelnet/{stem}"),
                    path: p,
                    dataset: "modelnet".into(),
                    category: Some(class.clone()),
                    split: Some(split.clone()),
                    scanned: false,
                });
            }
        }
    }
}

fn walk_ycb(dir: &Path, d: &mut Discovery) {
    for obj_dir in entries(dir, d).into_iter().filter(|p| p.is_dir()) {
        let name = dir_name(&obj_dir);
        let mut chosen = None;
        'outer: for sub in ["google_16k", "tsdf", "poisson"] {
            let sub_dir = obj_dir.join(sub);
            if !sub_dir.is_dir() {
                continue;
            }
            let files = entries(&sub_dir, d);
            for pref in ["textured.obj", "nontextured.ply", "nontextured.stl"] {
                if let Some(p) =
                    files.iter().find(|p| p.file_name().is_some_and(|n| n == pref) && p.is_file())
                {
                    chosen = Some(p.clone());
                    break 'outer;
                }
            }
            if let Some(p) = files.iter().find(|p| is_mesh_name(p) && p.is_file()) {
                chosen = Some(p.clone());
                break;
            }
        }
        match chosen {
            Some(path) => d.candidates.push(Candidate {
                key: format!("ycb/{name}"),
                path,
                dataset: "ycb".into(),
                category: None,
                split: None,
                scanned: true,
            }),
            None => d.rejected.push(Rejected {
                path: obj_dir,
                error: "no mesh in google_16k/, tsdf/ or poisson/".into(),
            }),
        }
    }
}

/// Model id -> class name, from a PSB-format class file.
pub type Classes = BTreeMap<String, String>;

/// Reads a PSB-format `.cla` file: `PSB 1`, then `numClasses numModels`, then for each class a
/// line `name parent count` followed by `count` model ids.
pub fn read_classes(path: &Path) -> Result<Classes, String> {
    let text = std::fs::read(path)
        .map_err(|e| format!("cannot read the class file: {}", io_reason(&e)))?;
    let text = String::from_utf8_lossy(&text);
    let mut tokens = text.split_whitespace();
    let bad = |what: &str| format!("not a PSB class file: {what}");
    if tokens.next() != Some("PSB") {
        return Err(bad("the first word is not PSB"));
    }
    tokens.next().ok_or_else(|| bad("no version"))?;
    let n_classes: usize =
        tokens.next().and_then(|t| t.parse().ok()).ok_or_else(|| bad("no class count"))?;
    let _n_models: usize =
        tokens.next().and_then(|t| t.parse().ok()).ok_or_else(|| bad("no model count"))?;
    let mut out = Classes::new();
    for c in 0..n_classes {
        let name = tokens
            .next()
            .ok_or_else(|| bad(&format!("class {} of {n_classes} is missing", c + 1)))?;
        let _parent = tokens.next().ok_or_else(|| bad(&format!("class {name} has no parent")))?;
        let count: usize = tokens
            .next()
            .and_then(|t| t.parse().ok())
            .ok_or_else(|| bad(&format!("class {name} has no model count")))?;
        for _ in 0..count {
            let id = tokens
                .next()
                .ok_or_else(|| bad(&format!("class {name} lists fewer than {count} models")))?;
            out.insert(id.to_string(), name.to_string());
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn files_differing_by_extension_keep_it_in_their_keys() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("shapes");
        std::fs::create_dir(&f).unwrap();
        for n in ["cube.obj", "cube.off", "ball.stl"] {
            std::fs::write(f.join(n), "x").unwrap();
        }
        let d = discover(&[f], Layout::Flat, &DiscoverOptions::default());
        let keys: Vec<&str> = d.candidates.iter().map(|c| c.key.as_str()).collect();
        assert_eq!(keys, ["shapes/ball", "shapes/cube.obj", "shapes/cube.off"]);
        assert!(d.rejected.is_empty());
    }

    #[test]
    fn psb_ids() {
        assert_eq!(psb_id("PSB_1298"), Some("1298"));
        assert_eq!(psb_id("M0042"), Some("0042"));
        assert_eq!(psb_id("Mug"), None);
        assert_eq!(psb_id("PSB_"), None);
    }

    #[test]
    fn class_file_errors_say_what_is_wrong() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.cla");
        std::fs::write(&p, "PSB 1\n2 3\nCup 0 2\n1\n2\nVase 0 5\n3\n").unwrap();
        let err = read_classes(&p).unwrap_err();
        assert!(err.contains("class Vase lists fewer than 5 models"), "{err}");
        std::fs::write(&p, "PSB 1\n1 2\nCup 0 2\n1\n2\n").unwrap();
        let c = read_classes(&p).unwrap();
        assert_eq!(c.get("2").map(String::as_str), Some("Cup"));
    }
}

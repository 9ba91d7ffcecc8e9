//! The view CNN run by ONNX Runtime through `ort` (DESIGN 2.6): finding and loading the runtime
//! library at run time, opening a model, checking its shapes, and turning views into features.
//!
//! # Finding ONNX Runtime
//!
//! `ort` is built with `load-dynamic`: nothing links against ONNX Runtime, and the shared
//! library is opened the first time a model is loaded. [`find_runtime`] looks, in order, at
//!
//! 1. `ORT_DYLIB_PATH`, when set and not empty (used as given, even if it does not exist, so a
//!    wrong value is reported rather than silently replaced);
//! 2. the library a caller handed over with [`use_runtime`] (the Python package passes the one
//!    in the `onnxruntime` wheel it depends on);
//! 3. `.ort/onnxruntime/capi/libonnxruntime.so*` (`libonnxruntime*.dylib` on macOS) under the
//!    current directory and each of its ancestors, then under the executable's directory and
//!    each of its ancestors (so `target/release/dexnet` finds the repository's `.ort/`), then
//!    under the checkout this crate was built from (so `cargo install --path .` keeps finding
//!    it from any folder);
//! 4. an installed `onnxruntime` Python package: `onnxruntime/capi/` in the `site-packages` and
//!    `dist-packages` folders of the active virtual environment (`VIRTUAL_ENV`), conda
//!    (`CONDA_PREFIX`), the user's `~/.local` and the system's `/usr/local` and `/usr`.
//!
//! That `.ort/` folder is what [`INSTALL_HINT`]'s pip command creates. When nothing is found, or
//! the library fails to load, the error says where it looked and how to install it; nothing
//! panics.
//!
//! # Model contract
//!
//! A model has one float32 input `[batch, 1, H, W]` with `H = W` (a batch of views, intensities
//! as [`super::render`] documents) and one float32 output `[batch, F]` (one feature vector per
//! view; the shipped model's features are non-negative). The batch dimension may be symbolic or
//! fixed at [`NUM_VIEWS`]. Any ONNX file with that contract can replace the shipped one.

use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

use ort::session::Session;
use ort::session::builder::GraphOptimizationLevel;
use ort::value::TensorRef;

use super::pca::short_hash;
use super::render::{NUM_VIEWS, Views};

/// The ONNX Runtime release the shipped model and this crate are tested with.
pub const ORT_VERSION: &str = "1.31.1";

/// How to install ONNX Runtime; every "not found" or "cannot load" error ends with it.
pub const INSTALL_HINT: &str = "install it from the repository root with `pip install --target .ort onnxruntime==1.31.1`, \
or set ORT_DYLIB_PATH to the path of libonnxruntime.so";

/// The model file shipped in `fixtures/models/`, compiled in so the binary always has one: the
/// default for new databases.
pub static SHIPPED_MODEL: &[u8] = include_bytes!("../../fixtures/models/dexnet-mvcnn32-v2.onnx");
/// The shipped model's name (its file name without the extension).
pub const SHIPPED_MODEL_NAME: &str = "dexnet-mvcnn32-v2";

/// Models shipped by earlier releases, as (name, bytes), still compiled in: embeddings are only
/// comparable under the model that made them, so a database embedded with one of these keeps
/// using it (and says so) until `build --model` replaces it (issue 17).
pub static EARLIER_MODELS: &[(&str, &[u8])] =
    &[("dexnet-mvcnn32-v1", include_bytes!("../../fixtures/models/dexnet-mvcnn32-v1.onnx"))];

/// Why the CNN could not be loaded or run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    #[error("onnx runtime not found (looked for {searched}); {hint}", hint = INSTALL_HINT)]
    RuntimeMissing { searched: String },
    #[error("cannot load onnx runtime from {path}: {reason}; {hint}", hint = INSTALL_HINT)]
    RuntimeLoad { path: PathBuf, reason: String },
    #[error("cannot read model {path}: {source}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("model {name} cannot be opened by onnx runtime: {reason}")]
    Invalid { name: String, reason: String },
    #[error(
        "model {name} must take one float32 input [batch, 1, H, W] with H = W and give one float32 output [batch, F], but {found}"
    )]
    Contract { name: String, found: String },
    #[error("model {name} expects {expected}x{expected} views but was given {found}x{found}")]
    ViewSize { name: String, expected: usize, found: usize },
    #[error("onnx runtime failed running model {name}: {reason}")]
    Run { name: String, reason: String },
}

/// The library handed over by [`use_runtime`].
static HANDED_OVER: OnceLock<PathBuf> = OnceLock::new();

/// Uses the ONNX Runtime library at `path` unless `ORT_DYLIB_PATH` names another (the first
/// call wins; later ones are ignored). The Python package calls it with its wheel's library.
pub fn use_runtime(path: PathBuf) {
    let _ = HANDED_OVER.set(path);
}

/// The `python3.*/site-packages` and `dist-packages` folders under `prefix/lib`.
fn site_packages(prefix: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let lib = prefix.join("lib");
    let Ok(entries) = std::fs::read_dir(&lib) else { return out };
    let mut pythons: Vec<PathBuf> = entries
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_str().is_some_and(|n| n.starts_with("python3")))
        .map(|e| e.path())
        .collect();
    pythons.sort();
    for py in pythons {
        out.push(py.join("site-packages"));
        out.push(py.join("dist-packages"));
    }
    out
}

/// Where ONNX Runtime was found, by the rules in the module docs.
pub fn find_runtime() -> Result<PathBuf, ModelError> {
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH").filter(|p| !p.is_empty()) {
        return Ok(PathBuf::from(p));
    }
    if let Some(p) = HANDED_OVER.get() {
        return Ok(p.clone());
    }
    let mut roots: Vec<PathBuf> = Vec::new();
    if let Ok(cwd) = std::env::current_dir() {
        roots.extend(cwd.ancestors().map(Path::to_path_buf));
    }
    if let Ok(exe) = std::env::current_exe()
        && let Some(dir) = exe.parent()
    {
        roots.extend(dir.ancestors().map(Path::to_path_buf));
    }
    roots.push(PathBuf::from(env!("CARGO_MANIFEST_DIR")));
    let mut prefixes: Vec<PathBuf> = ["VIRTUAL_ENV", "CONDA_PREFIX"]
        .iter()
        .filter_map(|v| std::env::var_os(v).filter(|p| !p.is_empty()).map(PathBuf::from))
        .collect();
    if let Some(home) = std::env::var_os("HOME").filter(|p| !p.is_empty()) {
        prefixes.push(PathBuf::from(home).join(".local"));
    }
    prefixes.extend([PathBuf::from("/usr/local"), PathBuf::from("/usr")]);
    let packages: Vec<PathBuf> = prefixes.iter().flat_map(|p| site_packages(p)).collect();
    find_runtime_in(None, &roots, &packages)
}

/// [`find_runtime`] with the environment variable's value, the `.ort` search roots and the
/// Python package folders given.
pub fn find_runtime_in(
    env_path: Option<PathBuf>,
    roots: &[PathBuf],
    python_packages: &[PathBuf],
) -> Result<PathBuf, ModelError> {
    if let Some(p) = env_path
        && !p.as_os_str().is_empty()
    {
        return Ok(p);
    }
    let prefix = format!("{}onnxruntime", std::env::consts::DLL_PREFIX);
    let suffix = std::env::consts::DLL_SUFFIX;
    let dirs = roots
        .iter()
        .map(|root| root.join(".ort").join("onnxruntime").join("capi"))
        .chain(python_packages.iter().map(|p| p.join("onnxruntime").join("capi")));
    for dir in dirs {
        let Ok(entries) = std::fs::read_dir(&dir) else { continue };
        // `libonnxruntime.so.1.31.1` and the like, never `libonnxruntime_providers_*`; the
        // sorted first match keeps the choice independent of directory order.
        let mut found: Vec<PathBuf> = entries
            .filter_map(|e| e.ok())
            .map(|e| e.path())
            .filter(|p| {
                p.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                    n.strip_prefix(&prefix)
                        .is_some_and(|rest| rest.starts_with(suffix) || rest.starts_with('.'))
                        && n.contains(suffix)
                })
            })
            .collect();
        found.sort();
        if let Some(p) = found.into_iter().next() {
            return Ok(p);
        }
    }
    let mut tops: Vec<String> = Vec::new();
    for r in roots {
        // Each chain of ancestors once: a folder whose parent comes next is named by its leaf.
        let shown = r.display().to_string();
        if !tops.iter().any(|t| shown.starts_with(t.as_str()) || t.starts_with(&shown)) {
            tops.push(shown);
        }
    }
    let pkgs: Vec<String> =
        python_packages.iter().filter(|p| p.is_dir()).map(|p| p.display().to_string()).collect();
    Err(ModelError::RuntimeMissing {
        searched: format!(
            "ORT_DYLIB_PATH; .ort/onnxruntime/capi/{prefix}{suffix}* under {} and their parents; onnxruntime/capi in the Python packages {}",
            if tops.is_empty() { "no folder".to_string() } else { tops.join(", ") },
            if pkgs.is_empty() { "(none found)".to_string() } else { pkgs.join(", ") }
        ),
    })
}

/// The process-wide environment, created once the library has loaded. A failure is not
/// remembered, so installing the library and retrying works without a restart.
static ENVIRONMENT: OnceLock<ort::environment::Environment> = OnceLock::new();
static INIT: Mutex<()> = Mutex::new(());

/// Loads ONNX Runtime (once per process) and returns its environment.
pub fn runtime() -> Result<&'static ort::environment::Environment, ModelError> {
    if let Some(env) = ENVIRONMENT.get() {
        return Ok(env);
    }
    let _guard = INIT.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(env) = ENVIRONMENT.get() {
        return Ok(env);
    }
    let path = find_runtime()?;
    let load = |reason: String| ModelError::RuntimeLoad { path: path.clone(), reason };
    let builder = ort::init_from(&path).map_err(|e| load(e.to_string()))?;
    let env = builder.with_name("dexnet").build().map_err(|e| load(e.to_string()))?;
    Ok(ENVIRONMENT.get_or_init(|| env))
}

/// An opened CNN: a session plus what its contract says about it.
pub struct CnnModel {
    session: Session,
    name: String,
    id: String,
    view_size: usize,
    feature_dim: usize,
    /// A fixed batch size, when the model has one (it must then be [`NUM_VIEWS`]).
    batch: Option<usize>,
}

impl std::fmt::Debug for CnnModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CnnModel")
            .field("name", &self.name)
            .field("id", &self.id)
            .field("view_size", &self.view_size)
            .field("feature_dim", &self.feature_dim)
            .finish()
    }
}

impl CnnModel {
    /// Opens the model compiled into the binary ([`SHIPPED_MODEL`]).
    pub fn shipped() -> Result<CnnModel, ModelError> {
        CnnModel::from_bytes(SHIPPED_MODEL, SHIPPED_MODEL_NAME)
    }

    /// Opens an ONNX file (e.g. from `--model PATH`); its name is the file stem.
    pub fn load(path: &Path) -> Result<CnnModel, ModelError> {
        let bytes = std::fs::read(path)
            .map_err(|source| ModelError::Read { path: path.to_path_buf(), source })?;
        let name = path
            .file_stem()
            .map_or_else(|| path.display().to_string(), |s| s.to_string_lossy().into_owned());
        CnnModel::from_bytes(&bytes, &name)
    }

    /// Opens a model from its bytes. The session runs on one thread: callers parallelise over
    /// objects, and one intra-op thread keeps results independent of the machine.
    pub fn from_bytes(bytes: &[u8], name: &str) -> Result<CnnModel, ModelError> {
        let env = runtime()?;
        let invalid = |reason: String| ModelError::Invalid { name: name.to_string(), reason };
        let session = Session::builder(env)
            .map_err(|e| invalid(e.to_string()))?
            .with_optimization_level(GraphOptimizationLevel::Level3)
            .map_err(|e| invalid(e.to_string()))?
            .with_intra_threads(1)
            .map_err(|e| invalid(e.to_string()))?
            .with_inter_threads(1)
            .map_err(|e| invalid(e.to_string()))?
            .commit_from_memory(bytes)
            .map_err(|e| invalid(e.to_string()))?;
        let contract = |found: String| ModelError::Contract { name: name.to_string(), found };
        if session.inputs().len() != 1 || session.outputs().len() != 1 {
            return Err(contract(format!(
                "it has {} inputs and {} outputs",
                session.inputs().len(),
                session.outputs().len()
            )));
        }
        let float = ort::value::TensorElementType::Float32;
        let input = session.inputs()[0].dtype();
        let output = session.outputs()[0].dtype();
        let (Some(ishape), Some(oshape)) = (input.tensor_shape(), output.tensor_shape()) else {
            return Err(contract("an input or output is not a tensor".into()));
        };
        let (ishape, oshape): (Vec<i64>, Vec<i64>) =
            (ishape.iter().copied().collect(), oshape.iter().copied().collect());
        let shapes_ok = input.tensor_type() == Some(float)
            && output.tensor_type() == Some(float)
            && ishape.len() == 4
            && ishape[1] == 1
            && ishape[2] > 0
            && ishape[2] == ishape[3]
            && oshape.len() == 2
            && oshape[1] > 0
            && (ishape[0] < 0 || ishape[0] == NUM_VIEWS as i64)
            && (oshape[0] < 0 || oshape[0] == ishape[0]);
        if !shapes_ok {
            return Err(contract(format!(
                "its input is {ishape:?} and its output {oshape:?} (-1 is a free dimension)"
            )));
        }
        Ok(CnnModel {
            session,
            name: name.to_string(),
            id: short_hash(bytes),
            view_size: ishape[2] as usize,
            feature_dim: oshape[1] as usize,
            batch: (ishape[0] > 0).then_some(ishape[0] as usize),
        })
    }

    /// The model's name (file stem).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// A stable identity for records: the first 16 hex digits of the BLAKE3 hash of the file.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// The side `H = W` of the views the model reads.
    pub fn view_size(&self) -> usize {
        self.view_size
    }

    /// The length `F` of one view's feature vector.
    pub fn feature_dim(&self) -> usize {
        self.feature_dim
    }

    /// Per-view features, `[views, F]` row-major, for all views in one batch.
    pub fn view_features(&mut self, views: &Views) -> Result<Vec<f32>, ModelError> {
        if views.size != self.view_size {
            return Err(ModelError::ViewSize {
                name: self.name.clone(),
                expected: self.view_size,
                found: views.size,
            });
        }
        let count = views.pixels.len() / (views.size * views.size);
        let run = |reason: String| ModelError::Run { name: self.name.clone(), reason };
        if self.batch.is_some_and(|b| b != count) {
            return Err(run(format!(
                "it takes batches of {} views, not {count}",
                self.batch.unwrap_or(0)
            )));
        }
        let shape = [count, 1, views.size, views.size];
        let input = TensorRef::from_array_view((shape, views.pixels.as_slice()))
            .map_err(|e| run(e.to_string()))?;
        let outputs = self.session.run(ort::inputs![input]).map_err(|e| run(e.to_string()))?;
        let (oshape, data) =
            outputs[0].try_extract_tensor::<f32>().map_err(|e| run(e.to_string()))?;
        if oshape.len() != 2 || oshape[0] != count as i64 || oshape[1] != self.feature_dim as i64 {
            return Err(run(format!("it returned shape {:?}", oshape.iter().collect::<Vec<_>>())));
        }
        if data.iter().any(|x| !x.is_finite()) {
            return Err(run("it returned a non-finite feature".into()));
        }
        Ok(data.to_vec())
    }

    /// The object's feature vector: per-view features max-pooled over the views (length `F`).
    pub fn pooled_features(&mut self, views: &Views) -> Result<Vec<f32>, ModelError> {
        let per_view = self.view_features(views)?;
        Ok(max_pool(&per_view, self.feature_dim))
    }
}

/// Element-wise maximum over the rows of a `[n, dim]` row-major matrix.
pub fn max_pool(rows: &[f32], dim: usize) -> Vec<f32> {
    let mut out = vec![f32::NEG_INFINITY; dim];
    for row in rows.chunks_exact(dim) {
        for (o, &x) in out.iter_mut().zip(row) {
            *o = o.max(x);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::embed::render::{ViewParams, render_views};

    #[test]
    fn missing_runtime_error_says_how_to_install() {
        let err = find_runtime_in(None, &[std::env::temp_dir().join("no-such-dexnet-dir")], &[])
            .unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("pip install --target .ort onnxruntime==1.31.1"), "{msg}");
        assert!(msg.contains("ORT_DYLIB_PATH"), "{msg}");
        assert!(matches!(err, ModelError::RuntimeMissing { .. }));
        // An explicit environment variable wins, even over a found library.
        let p = PathBuf::from("/somewhere/libonnxruntime.so");
        assert_eq!(find_runtime_in(Some(p.clone()), &[], &[]).unwrap(), p);
        // An empty variable is the same as none.
        assert!(find_runtime_in(Some(PathBuf::new()), &[], &[]).is_err());
    }

    #[test]
    fn search_finds_versioned_library_but_not_providers() {
        let root = std::env::temp_dir().join(format!("dexnet-ort-search-{}", std::process::id()));
        let capi = root.join(".ort/onnxruntime/capi");
        std::fs::create_dir_all(&capi).unwrap();
        let lib =
            format!("{}onnxruntime{}", std::env::consts::DLL_PREFIX, std::env::consts::DLL_SUFFIX);
        std::fs::write(
            capi.join(format!(
                "{}onnxruntime_providers_shared{}",
                std::env::consts::DLL_PREFIX,
                std::env::consts::DLL_SUFFIX
            )),
            b"",
        )
        .unwrap();
        assert!(find_runtime_in(None, std::slice::from_ref(&root), &[]).is_err());
        std::fs::write(capi.join(format!("{lib}.1.31.1")), b"").unwrap();
        assert_eq!(
            find_runtime_in(None, &[root.join("missing"), root.clone()], &[]).unwrap(),
            capi.join(format!("{lib}.1.31.1"))
        );
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn an_installed_onnxruntime_python_package_is_found() {
        let venv = tempfile::tempdir().unwrap();
        let capi = venv.path().join("lib/python3.11/site-packages/onnxruntime/capi");
        std::fs::create_dir_all(&capi).unwrap();
        let lib = format!(
            "{}onnxruntime{}.1.31.1",
            std::env::consts::DLL_PREFIX,
            std::env::consts::DLL_SUFFIX
        );
        std::fs::write(capi.join(&lib), b"").unwrap();
        let pkgs = site_packages(venv.path());
        assert!(pkgs.contains(&venv.path().join("lib/python3.11/site-packages")), "{pkgs:?}");
        let none = tempfile::tempdir().unwrap();
        let roots = [none.path().to_path_buf()];
        assert_eq!(find_runtime_in(None, &roots, &pkgs).unwrap(), capi.join(&lib));
        // .ort under a root comes first.
        let ort = none.path().join(".ort/onnxruntime/capi");
        std::fs::create_dir_all(&ort).unwrap();
        std::fs::write(ort.join(&lib), b"").unwrap();
        assert_eq!(find_runtime_in(None, &roots, &pkgs).unwrap(), ort.join(&lib));
        // The error names where it looked.
        std::fs::remove_file(ort.join(&lib)).unwrap();
        std::fs::remove_file(capi.join(&lib)).unwrap();
        let msg = find_runtime_in(None, &roots, &pkgs).unwrap_err().to_string();
        assert!(msg.contains(&none.path().display().to_string()), "{msg}");
        assert!(msg.contains("site-packages"), "{msg}");
    }

    #[test]
    fn max_pool_takes_elementwise_maximum() {
        assert_eq!(max_pool(&[1.0, 5.0, 3.0, 2.0, -1.0, 4.0], 2), vec![3.0, 5.0]);
    }

    /// Runs the shipped model when ONNX Runtime can be found the way `dexnet` finds it, and
    /// otherwise checks that opening it fails with the install hint instead of panicking.
    #[test]
    fn shipped_model_gives_documented_shape_and_repeats() {
        let mut model = match CnnModel::shipped() {
            Ok(model) => model,
            Err(e @ (ModelError::RuntimeMissing { .. } | ModelError::RuntimeLoad { .. })) => {
                let msg = e.to_string();
                assert!(msg.contains("pip install --target .ort onnxruntime==1.31.1"), "{msg}");
                assert!(msg.contains("ORT_DYLIB_PATH"), "{msg}");
                return;
            }
            Err(e) => panic!("the shipped model does not open: {e}"),
        };
        assert_eq!(model.view_size(), crate::embed::render::VIEW_SIZE);
        assert_eq!(model.feature_dim(), crate::embed::FEATURE_DIM);
        let mesh =
            crate::embed::render::tests::icosphere(nalgebra::Point3::new(0.0, 0.0, 0.0), 0.05, 2);
        let views = render_views(&mesh, &ViewParams::default());
        let a = model.view_features(&views).unwrap();
        assert_eq!(a.len(), NUM_VIEWS * model.feature_dim());
        let b = model.view_features(&views).unwrap();
        assert_eq!(a, b);
        let pooled = model.pooled_features(&views).unwrap();
        assert_eq!(pooled.len(), model.feature_dim());
        assert!(pooled.iter().all(|x| x.is_finite() && *x >= 0.0));
        // Views of the wrong size are refused, not run.
        let small = render_views(&mesh, &ViewParams { size: 16, ..ViewParams::default() });
        assert!(matches!(model.view_features(&small), Err(ModelError::ViewSize { .. })));
        // A file that is not ONNX is an error, not a panic.
        assert!(matches!(
            CnnModel::from_bytes(b"not a model", "junk"),
            Err(ModelError::Invalid { .. })
        ));
    }
}

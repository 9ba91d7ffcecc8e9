//! The `dexnet._native` extension module: one class, [`Snapshot`], a read transaction on a
//! dexnet database (the live dataset or a named release), whose methods hand back numpy arrays
//! and plain Python values. The `dexnet` Python package (`python/dexnet/`) wraps it in the
//! documented API; every method there opens a snapshot, reads, and closes it again, so no file
//! lock is held while the interpreter is idle.
//!
//! Reads run with the interpreter detached and inside `catch_unwind`: a panic (redb trusts the
//! pages of large files, so damage can surface as one) becomes `dexnet.DatabaseError` with the
//! message the command line gives, never an aborted interpreter.

mod errors;
mod jobs;

use std::panic::AssertUnwindSafe;
use std::path::PathBuf;
use std::sync::Mutex;

use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{Element, PyArrayDyn};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use dexnet::pipeline::snapshot::{GraspCols, ObjectRow, Snapshot as State};
use errors::{Failure, IntoFailure, Kind};

/// `shape`-shaped numpy array owning `v` (no copy: numpy keeps the Rust buffer).
fn array<'py, T: Element>(
    py: Python<'py>,
    shape: &[usize],
    v: Vec<T>,
) -> PyResult<Bound<'py, PyAny>> {
    let a = ArrayD::from_shape_vec(IxDyn(shape), v)
        .map_err(|e| PyValueError::new_err(format!("array of the wrong size: {e}")))?;
    Ok(PyArrayDyn::from_owned_array(py, a).into_any())
}

/// `Snapshot.sdf`'s answer: values, origin, voxel size, padding.
type SdfTuple<'py> = (Bound<'py, PyAny>, Bound<'py, PyAny>, f64, Option<u32>);

/// A JSON document as Python values (dicts, lists, str, int, float, bool, None).
fn json_to_py<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    use pyo3::IntoPyObjectExt;
    Ok(match v {
        serde_json::Value::Null => py.None().into_bound(py),
        serde_json::Value::Bool(b) => b.into_bound_py_any(py)?,
        serde_json::Value::Number(n) => match (n.as_i64(), n.as_u64(), n.as_f64()) {
            (Some(i), _, _) => i.into_bound_py_any(py)?,
            (None, Some(u), _) => u.into_bound_py_any(py)?,
            (None, None, f) => f.unwrap_or(f64::NAN).into_bound_py_any(py)?,
        },
        serde_json::Value::String(s) => s.into_bound_py_any(py)?,
        serde_json::Value::Array(a) => {
            let items = a.iter().map(|x| json_to_py(py, x)).collect::<PyResult<Vec<_>>>()?;
            PyList::new(py, items)?.into_any()
        }
        serde_json::Value::Object(m) => {
            let d = PyDict::new(py);
            for (k, x) in m {
                d.set_item(k, json_to_py(py, x)?)?;
            }
            d.into_any()
        }
    })
}

/// One read transaction on a dexnet database: every method reads the same committed state.
///
/// Opened read-only; while it is open this process holds the file, and a `dexnet build` in
/// another process cannot open it for writing, so close it (or use it as a context manager)
/// as soon as the block of reads is done.
#[pyclass(module = "dexnet._native")]
pub struct Snapshot {
    path: String,
    release: Option<String>,
    generation: u64,
    state: Mutex<Option<State>>,
}

impl Snapshot {
    /// Runs `f` on the open state with the interpreter detached, turning a panic into the
    /// store's "damaged" error.
    fn run<T: Send, E: IntoFailure>(
        &self,
        py: Python<'_>,
        f: impl FnOnce(&State) -> Result<T, E> + Send,
    ) -> PyResult<T> {
        let path = self.path.clone();
        let out = py.detach(|| {
            let guard = self.state.lock().map_err(|_| {
                Failure::new(Kind::Other, "this snapshot failed earlier; open a new one")
            })?;
            let Some(state) = guard.as_ref() else {
                return Err(Failure::new(
                    Kind::Value,
                    "this snapshot is closed; open a new one with Database.snapshot()",
                ));
            };
            match std::panic::catch_unwind(AssertUnwindSafe(|| f(state))) {
                Ok(r) => r.map_err(IntoFailure::into_failure),
                Err(panic) => Err(damaged(&path, &*panic)),
            }
        });
        out.map_err(PyErr::from)
    }
}

/// The store's message for a file whose reading panicked.
fn damaged(path: &str, panic: &(dyn std::any::Any + Send)) -> Failure {
    let e = dexnet::store::StoreError::Damaged {
        path: PathBuf::from(path),
        detail: dexnet::store::panic_message(panic),
    };
    Failure::new(Kind::Database, e.to_string())
}

fn grasp_dict<'py>(
    py: Python<'py>,
    c: GraspCols,
    with_index: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let n = c.n;
    let d = PyDict::new(py);
    if with_index {
        d.set_item("object_index", array(py, &[n], c.object_index)?)?;
    }
    d.set_item("grasp_id", array(py, &[n], c.id)?)?;
    d.set_item("center", array(py, &[n, 3], c.center)?)?;
    d.set_item("axis", array(py, &[n, 3], c.axis)?)?;
    d.set_item("width", array(py, &[n], c.width)?)?;
    d.set_item("contacts", array(py, &[n, 2, 3], c.contacts)?)?;
    d.set_item("normals", array(py, &[n, 2, 3], c.normals)?)?;
    d.set_item("pf", array(py, &[n], c.pf)?)?;
    d.set_item("successes", array(py, &[n], c.successes)?)?;
    d.set_item("samples", array(py, &[n], c.samples)?)?;
    d.set_item("epsilon", array(py, &[n], c.epsilon)?)?;
    d.set_item("closure", array(py, &[n], c.closure)?)?;
    if let Some(a) = c.approach {
        d.set_item("approach_free", array(py, &[n], a.free)?)?;
        d.set_item("approach_best", array(py, &[n], a.best)?)?;
        d.set_item("approach_direction", array(py, &[n, 3], a.direction)?)?;
        d.set_item("approach_clearance", array(py, &[n], a.clearance)?)?;
        d.set_item("approach_fits", array(py, &[n], a.fits)?)?;
        d.set_item("hand_pf", array(py, &[n], a.hand_pf)?)?;
        d.set_item("approach_angles", c.approach_angles)?;
    }
    Ok(d)
}

fn row_dict<'py>(py: Python<'py>, row: ObjectRow) -> PyResult<Bound<'py, PyDict>> {
    let o = &row.record;
    let d = PyDict::new(py);
    d.set_item("key", &o.key)?;
    d.set_item("dataset", &o.dataset)?;
    d.set_item("category", &o.category)?;
    d.set_item("split", &o.split)?;
    d.set_item("scanned", o.scanned)?;
    d.set_item("vertices", o.stats.vertices)?;
    d.set_item("faces", o.stats.faces)?;
    d.set_item("watertight", o.stats.watertight)?;
    d.set_item("stages", row.stages.clone())?;
    d.set_item("grasps", row.grasps)?;
    d.set_item("best_pf", row.best_pf)?;
    Ok(d)
}

#[pymethods]
impl Snapshot {
    /// Opens `path` read-only and begins one read transaction; with `release`, the frozen
    /// contents of that named release instead of the live dataset.
    #[new]
    #[pyo3(signature = (path, release=None))]
    fn new(py: Python<'_>, path: PathBuf, release: Option<String>) -> PyResult<Snapshot> {
        let shown = path.display().to_string();
        let opened = py.detach(|| {
            match std::panic::catch_unwind(AssertUnwindSafe(|| {
                let st = State::open(&path, &shown, release.as_deref())
                    .map_err(IntoFailure::into_failure)?;
                let generation = st.read_tx().meta().map_err(IntoFailure::into_failure)?.generation;
                Ok((st, generation))
            })) {
                Ok(r) => r,
                Err(panic) => Err(damaged(&shown, &*panic)),
            }
        });
        let (state, generation) = opened?;
        Ok(Snapshot { path: shown, release, generation, state: Mutex::new(Some(state)) })
    }

    /// The database path as given.
    #[getter]
    fn path(&self) -> &str {
        &self.path
    }

    /// The release this snapshot reads, or None for the live dataset.
    #[getter]
    fn release(&self) -> Option<&str> {
        self.release.as_deref()
    }

    /// The dataset generation this snapshot sees (advanced by every committed write).
    #[getter]
    fn generation(&self) -> u64 {
        self.generation
    }

    /// Ends the read transaction and lets go of the file. Later reads raise ValueError.
    fn close(&self, py: Python<'_>) {
        let state = py.detach(|| self.state.lock().ok().and_then(|mut g| g.take()));
        drop(state);
    }

    /// Whether `close` has not been called yet.
    #[getter]
    fn is_open(&self) -> bool {
        self.state.lock().map(|g| g.is_some()).unwrap_or(false)
    }

    /// The `meta` table: schema_version, generation, tool_version, created_by.
    fn meta<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let m = self.run(py, |s| s.read_tx().meta().map_err(IntoFailure::into_failure))?;
        let d = PyDict::new(py);
        d.set_item("schema_version", m.schema_version)?;
        d.set_item("generation", m.generation)?;
        d.set_item("tool_version", m.tool_version)?;
        d.set_item("created_by", m.created_by)?;
        Ok(d)
    }

    /// Object keys in order, those matching the glob `pattern` when given.
    #[pyo3(signature = (pattern=None))]
    fn keys(&self, py: Python<'_>, pattern: Option<String>) -> PyResult<Vec<String>> {
        self.run(py, |s| s.keys(pattern.as_deref()))
    }

    /// Panics inside the read guard, as a damaged page met inside redb would: the tests check
    /// that this surfaces as `dexnet.DatabaseError`, not as a `PanicException` or an abort.
    fn _panic_inside_a_read(&self, py: Python<'_>) -> PyResult<()> {
        self.run(py, |_| -> Result<(), Failure> {
            std::panic::panic_any("a read met an impossible page (test of the panic guard)")
        })
    }

    /// Whether an object `key` exists in this snapshot.
    fn contains(&self, py: Python<'_>, key: String) -> PyResult<bool> {
        self.run(py, |s| s.contains(&key))
    }

    /// One dict per object (key, dataset, category, split, scanned, vertices, faces,
    /// watertight, stages, grasps, best_pf).
    #[pyo3(signature = (pattern=None))]
    fn objects<'py>(
        &self,
        py: Python<'py>,
        pattern: Option<String>,
    ) -> PyResult<Bound<'py, PyList>> {
        let rows = self.run(py, |s| s.objects(pattern.as_deref()))?;
        let dicts = rows.into_iter().map(|r| row_dict(py, r)).collect::<PyResult<Vec<_>>>()?;
        PyList::new(py, dicts)
    }

    /// Everything `dexnet show --json` says of one object's record and stages.
    fn info<'py>(&self, py: Python<'py>, key: String) -> PyResult<Bound<'py, PyAny>> {
        let doc = self.run(py, |s| jobs::info(s, &key))?;
        json_to_py(py, &doc)
    }

    /// The preprocessed mesh: vertices (V, 3) float64 in the canonical frame (metres) and faces
    /// (F, 3) int64, counter-clockwise seen from outside.
    fn mesh<'py>(
        &self,
        py: Python<'py>,
        key: String,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let m = self.run(py, |s| s.mesh(&key))?;
        let (nv, nf) = (m.vertices.len(), m.faces.len());
        let v: Vec<f64> = m.vertices.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
        let f: Vec<i64> = m.faces.iter().flat_map(|t| t.map(i64::from)).collect();
        Ok((array(py, &[nv, 3], v)?, array(py, &[nf, 3], f)?))
    }

    /// The signed distance grid: values (d, d, d) float32 indexed [i][j][k] (metres, negative
    /// inside; voxel (i, j, k) is centred at origin + voxel_size * (i, j, k)), origin (3,)
    /// float64, voxel_size, padding.
    fn sdf<'py>(&self, py: Python<'py>, key: String) -> PyResult<SdfTuple<'py>> {
        let g = self.run(py, |s| s.sdf(&key))?;
        let d = g.dim;
        Ok((
            array(py, &[d, d, d], g.values)?,
            array(py, &[3], g.origin.to_vec())?,
            g.voxel_size,
            g.padding,
        ))
    }

    /// One object's grasps as a dict of arrays (see the package documentation).
    fn grasps<'py>(&self, py: Python<'py>, key: String) -> PyResult<Bound<'py, PyDict>> {
        let c = self.run(py, |s| s.grasps(&key))?;
        grasp_dict(py, c, false)
    }

    /// Every grasp of the objects matching `pattern`, concatenated, with `keys` and
    /// `object_index` (each grasp's row in `keys`).
    #[pyo3(signature = (pattern=None))]
    fn all_grasps<'py>(
        &self,
        py: Python<'py>,
        pattern: Option<String>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (keys, c) = self.run(py, |s| s.all_grasps(pattern.as_deref()))?;
        let d = grasp_dict(py, c, true)?;
        d.set_item("keys", keys)?;
        Ok(d)
    }

    /// The depthmap-gradient features: values (N, 2, 2, m, m) float32 (contact, gradient
    /// direction x/y, row, column) or (N, 4 m^2) with `flat`, and valid (N,) bool.
    #[pyo3(signature = (key, flat=false))]
    fn features<'py>(
        &self,
        py: Python<'py>,
        key: String,
        flat: bool,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let f = self.run(py, |s| s.features(&key))?;
        let m = (1..=64).find(|m| 4 * m * m == f.len);
        let values = match (flat, m) {
            (false, Some(m)) => array(py, &[f.n, 2, 2, m, m], f.values)?,
            _ => array(py, &[f.n, f.len], f.values)?,
        };
        Ok((values, array(py, &[f.n], f.valid)?))
    }

    /// The 100-d shape embedding (float32), or with `pooled` the CNN features before the PCA.
    #[pyo3(signature = (key, pooled=false))]
    fn embedding<'py>(
        &self,
        py: Python<'py>,
        key: String,
        pooled: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        let v = self.run(py, |s| s.embedding(&key, pooled))?;
        array(py, &[v.len()], v)
    }

    /// `dexnet similar --json`: the k nearest stored objects to a stored object or a mesh file.
    #[pyo3(signature = (key=None, mesh=None, k=10, scanned=false))]
    fn similar<'py>(
        &self,
        py: Python<'py>,
        key: Option<String>,
        mesh: Option<PathBuf>,
        k: usize,
        scanned: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        let doc =
            self.run(py, |s| jobs::similar(s, key.as_deref(), mesh.as_deref(), k, scanned))?;
        json_to_py(py, &doc)
    }

    /// `dexnet plan --json`: robust grasp planning on a stored object or a mesh file.
    #[pyo3(signature = (key=None, mesh=None, scanned=false, policy="dexnet".to_string(), iterations=2000, neighbors=10, seed=0, bandwidths=None, grasps=None, top=Some(10)))]
    #[allow(clippy::too_many_arguments)]
    fn plan<'py>(
        &self,
        py: Python<'py>,
        key: Option<String>,
        mesh: Option<PathBuf>,
        scanned: bool,
        policy: String,
        iterations: usize,
        neighbors: usize,
        seed: u64,
        bandwidths: Option<(f64, f64, f64)>,
        grasps: Option<usize>,
        top: Option<usize>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let req = jobs::PlanArgs { policy, iterations, neighbors, seed, bandwidths, grasps, top };
        let doc =
            self.run(py, |s| jobs::plan(s, key.as_deref(), mesh.as_deref(), scanned, &req))?;
        json_to_py(py, &doc)
    }
}

/// Hands the ONNX Runtime library at `path` to the embedding code (used unless ORT_DYLIB_PATH
/// names another; the first call wins). `import dexnet` calls it with the library of the
/// `onnxruntime` wheel the package depends on.
#[pyfunction]
fn use_onnxruntime(path: PathBuf) {
    dexnet::embed::model::use_runtime(path);
}

/// The ONNX Runtime library the embedding code would load, or None when none is found.
#[pyfunction]
fn onnxruntime_path() -> Option<String> {
    dexnet::embed::model::find_runtime().ok().map(|p| p.display().to_string())
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Snapshot>()?;
    m.add_function(wrap_pyfunction!(use_onnxruntime, m)?)?;
    m.add_function(wrap_pyfunction!(onnxruntime_path, m)?)?;
    m.add("SCHEMA_VERSION", dexnet::store::SCHEMA_VERSION)?;
    m.add("VERSION", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}

//! Export benchmark: writing 1,000,000 grasps to csv and to npz with `dexnet::export`, next to
//! pandas `DataFrame.to_csv`, `numpy.savez` and h5py writing the same table in the same run
//! (`tools/bench_export.py`). A plain `main` (no criterion) so each figure is printed next to
//! its peer's.
//!
//! ```sh
//! cargo bench --bench export
//! ```
//!
//! Environment: `EXPORT_BENCH_GRASPS` (default 1000000), `EXPORT_BENCH_OBJECTS` (default 1000,
//! the grasps spread evenly), `EXPORT_BENCH_RUNS` (runs per side, default 3, medians reported),
//! `DEXNET_PYTHON` (default the project's `.venv/bin/python` from `tools/setup.sh`, then
//! `~/peers/.venv/bin/python`, then `python3`; needs numpy, pandas and h5py). Without such a Python it still prints dexnet's figures. Files go to a temporary
//! folder on the same disk for both sides; each side's time covers building its output from
//! in-memory data and writing the file (dexnet from `ExportObject`s, the peers from numpy
//! arrays and a DataFrame already built), not reading the store or starting Python.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use dexnet::export::{ExportGrasp, ExportObject, csv, npz};
use dexnet::math::Point3;
use dexnet::mesh::TriMesh;

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// A deterministic stream of full-precision floats in [0, 1).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn synthetic(objects: usize, grasps: usize) -> Vec<ExportObject> {
    let mut rng = Lcg(0x5eed);
    let cube = TriMesh::new(
        (0..8)
            .map(|i| {
                Point3::new(
                    (i & 1) as f64 * 0.04 - 0.02,
                    (i >> 1 & 1) as f64 * 0.04 - 0.02,
                    (i >> 2) as f64 * 0.04 - 0.02,
                )
            })
            .collect(),
        vec![[0, 1, 3], [0, 3, 2]],
    );
    let per = grasps / objects;
    (0..objects)
        .map(|o| {
            let n = if o + 1 == objects { grasps - per * (objects - 1) } else { per };
            let grasps = (0..n as u32)
                .map(|id| {
                    let mut v = || rng.next() * 0.08 - 0.04;
                    let c = [v(), v(), v()];
                    let mut a = [v(), v(), v()];
                    let norm = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
                    a.iter_mut().for_each(|x| *x /= norm);
                    let h = 0.01 + rng.next() * 0.03;
                    let p =
                        |s: f64| [c[0] + s * h * a[0], c[1] + s * h * a[1], c[2] + s * h * a[2]];
                    let successes = (rng.next() * 51.0) as u32;
                    ExportGrasp {
                        id,
                        center: c,
                        axis: a,
                        width: 2.0 * h,
                        contacts: [p(-1.0), p(1.0)],
                        normals: [a, [-a[0], -a[1], -a[2]]],
                        pf: Some(successes as f64 / 50.0),
                        successes: Some(successes),
                        samples: Some(50),
                        epsilon: Some(rng.next() * 1e-3),
                        approach: None,
                    }
                })
                .collect();
            ExportObject {
                gripper: None,
                key: format!("bench/object_{o:05}"),
                dataset: "bench".into(),
                category: Some(["mug", "bottle", "box", "toy"][o % 4].into()),
                mesh: cube.clone(),
                obj_from_file: [1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1.],
                scale: 1.0,
                grasps,
                sdf: None,
                embedding: None,
            }
        })
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn time(runs: usize, mut f: impl FnMut()) -> f64 {
    median(
        (0..runs)
            .map(|_| {
                let t = Instant::now();
                f();
                t.elapsed().as_secs_f64()
            })
            .collect(),
    )
}

fn python() -> Option<PathBuf> {
    let mut candidates: Vec<PathBuf> = Vec::new();
    if let Ok(p) = std::env::var("DEXNET_PYTHON") {
        candidates.push(p.into());
    }
    candidates.push(Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python"));
    if let Some(home) = std::env::var_os("HOME") {
        candidates.push(Path::new(&home).join("peers/.venv/bin/python"));
    }
    candidates.push("python3".into());
    candidates.into_iter().find(|p| {
        Command::new(p)
            .args(["-c", "import numpy, pandas, h5py"])
            .output()
            .is_ok_and(|o| o.status.success())
    })
}

fn main() {
    let n = env_usize("EXPORT_BENCH_GRASPS", 1_000_000);
    let m = env_usize("EXPORT_BENCH_OBJECTS", 1000).clamp(1, n.max(1));
    let runs = env_usize("EXPORT_BENCH_RUNS", 3).max(1);
    let objects = synthetic(m, n);
    let dir = tempfile::tempdir().expect("temporary folder");
    let csv_path = dir.path().join("dexnet.csv");
    let npz_path = dir.path().join("dexnet.npz");

    let t_csv = time(runs, || {
        let mut f = std::fs::File::create(&csv_path).unwrap();
        csv::write_csv(&objects, &mut f).unwrap();
    });
    let t_npz = time(runs, || {
        let mut f = std::fs::File::create(&npz_path).unwrap();
        npz::write_npz(&objects, &mut f).unwrap();
    });
    let size = |p: &Path| std::fs::metadata(p).map(|m| m.len() as f64 / 1e6).unwrap_or(0.0);
    println!(
        "export benchmark: {n} grasps over {m} objects, median of {runs} runs, {} cores",
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    println!("  dexnet csv  {t_csv:7.3} s  ({:.0} MB)", size(&csv_path));
    println!("  dexnet npz  {t_npz:7.3} s  ({:.0} MB)", size(&npz_path));

    let Some(py) = python() else {
        println!("  (no python3 with numpy, pandas and h5py: peer figures skipped)");
        return;
    };
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/bench_export.py");
    let out = Command::new(py)
        .arg(script)
        .arg(&npz_path)
        .arg(dir.path())
        .arg(runs.to_string())
        .output()
        .expect("run tools/bench_export.py");
    if !out.status.success() {
        println!("  peer failed: {}", String::from_utf8_lossy(&out.stderr));
        return;
    }
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).expect("peer JSON");
    let peer = |k: &str| doc[k].as_f64().unwrap_or(f64::NAN);
    let (p_csv, p_npz, p_h5) = (peer("pandas_to_csv_s"), peer("numpy_savez_s"), peer("h5py_s"));
    println!("  peers: pandas {}, numpy {}, h5py {}", doc["pandas"], doc["numpy"], doc["h5py"]);
    println!(
        "  pandas to_csv        {p_csv:7.3} s  ({:.0} MB)   pandas / dexnet = {:.1}x",
        peer("csv_mb"),
        p_csv / t_csv
    );
    println!(
        "  numpy savez          {p_npz:7.3} s  ({:.0} MB)   numpy / dexnet = {:.1}x",
        peer("npz_mb"),
        p_npz / t_npz
    );
    println!(
        "  h5py (same arrays)   {p_h5:7.3} s  ({:.0} MB)   h5py / dexnet npz = {:.1}x",
        peer("h5_mb"),
        p_h5 / t_npz
    );
    println!(
        "  pandas reads dexnet's csv: {} rows; dexnet's npz entries byte-identical to numpy's: {}",
        doc["csv_rows"], doc["npz_equal"]
    );
}

//! SDF benchmark: `dexnet::sdf::compute` against the pysdf peer (`shared/peers/sdf_peer.py`) on
//! the same meshes, grids and thread counts, plus query throughput and accuracy against brute
//! force. A plain `main` (no criterion) so each figure is printed next to the peer's, measured
//! in the same run.
//!
//! ```sh
//! cp -r ../shared/peers ~/peers && ~/peers/setup.sh && ~/peers/.venv/bin/python ~/peers/make_meshes.py
//! cargo bench --bench sdf                      # or tools/bench_sdf.sh
//! ```
//!
//! Environment: `DEXNET_PEERS` (default `~/peers`), `DEXNET_SHARED` (default `../shared` next to
//! the crate), `SDF_BENCH_RUNS` (runs per side, default 3), `SDF_BENCH_DIMS` (default `100,128`),
//! `SDF_BENCH_THREADS` (default `1,2`). Without the peer tools it still prints dexnet's figures.
//!
//! Timing follows `shared/peers/README.md`: compute time against the peer's `seconds` (its
//! acceleration structure plus evaluation, no Python start or mesh load), runs alternating
//! dexnet / peer, medians of each side, the ratio pysdf / dexnet.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use dexnet::math::{Point3, Vector3};
use dexnet::mesh::TriMesh;
use dexnet::sdf::{self, SdfGrid, SdfParams, SdfView, io, reference};

/// A minimal OBJ reader: `v` and `f` lines (polygons fanned, `a/b/c` and negative indices).
fn read_obj(path: &Path) -> Option<TriMesh> {
    let text = std::fs::read_to_string(path).ok()?;
    let mut vertices = Vec::new();
    let mut faces = Vec::new();
    for line in text.lines() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let c: Vec<f64> = it.take(3).filter_map(|s| s.parse().ok()).collect();
                if c.len() == 3 {
                    vertices.push(Point3::new(c[0], c[1], c[2]));
                }
            }
            Some("f") => {
                let n = vertices.len() as i64;
                let idx: Vec<u32> = it
                    .filter_map(|s| s.split('/').next()?.parse::<i64>().ok())
                    .map(|i| if i < 0 { (n + i) as u32 } else { (i - 1) as u32 })
                    .collect();
                for k in 1..idx.len().saturating_sub(1) {
                    faces.push([idx[0], idx[k], idx[k + 1]]);
                }
            }
            _ => {}
        }
    }
    Some(TriMesh::new(vertices, faces))
}

fn env_list(name: &str, default: &str) -> Vec<u32> {
    std::env::var(name)
        .unwrap_or_else(|_| default.to_string())
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect()
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() { f64::NAN } else { v[v.len() / 2] }
}

struct Peer {
    python: PathBuf,
    script: PathBuf,
}

impl Peer {
    fn find(dir: &Path) -> Option<Peer> {
        let python = dir.join(".venv/bin/python");
        let script = dir.join("sdf_peer.py");
        (python.exists() && script.exists()).then_some(Peer { python, script })
    }

    /// Runs pysdf once; its `seconds` and the grid it wrote.
    fn run(&self, mesh: &Path, dim: u32, threads: u32, out: &Path) -> Option<(f64, Vec<f32>)> {
        let o = Command::new(&self.python)
            .arg(&self.script)
            .arg(mesh)
            .arg(dim.to_string())
            .args(["--threads", &threads.to_string(), "--out"])
            .arg(out)
            .output()
            .ok()?;
        let text = String::from_utf8_lossy(&o.stdout);
        let secs: f64 =
            text.split("\"seconds\": ").nth(1)?.split([',', '}']).next()?.trim().parse().ok()?;
        let (_, values) = io::read_npy(&mut std::fs::File::open(out).ok()?).ok()?;
        Some((secs, values))
    }
}

fn time_dexnet(mesh: &TriMesh, dim: u32, threads: u32) -> (f64, SdfGrid) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads as usize).build().unwrap();
    let params = SdfParams { dim, padding: 5 };
    pool.install(|| {
        let t = Instant::now();
        let g = sdf::compute(mesh, &params).expect("sdf");
        (t.elapsed().as_secs_f64(), g)
    })
}

/// Accuracy on `n` deterministic sample cells against brute force: (max error within 3 voxels
/// of the surface, max error beyond, fraction of signs agreeing beyond 1 voxel), in voxels.
fn accuracy(mesh: &TriMesh, g: &SdfGrid, n: usize) -> (f64, f64, f64) {
    use rayon::prelude::*;
    let d = g.dim as usize;
    let h = g.voxel_size;
    let cells: Vec<usize> = (0..n as u64)
        .map(|s| (s.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 20) as usize % (d * d * d))
        .collect();
    let rows: Vec<(f64, f64, bool)> = cells
        .par_iter()
        .map(|&c| {
            let p = g.point(c / (d * d), (c / d) % d, c % d);
            let exact = reference::signed_distance(mesh, &p);
            let v = g.values[c] as f64;
            ((v.abs() - exact.abs()).abs() / h, exact / h, v.signum() == exact.signum())
        })
        .collect();
    let (mut near, mut far, mut n_sign, mut ok) = (0.0f64, 0.0f64, 0usize, 0usize);
    for (err, e, same) in rows {
        if e.abs() <= 3.0 {
            near = near.max(err);
        } else {
            far = far.max(err);
        }
        if e.abs() > 1.0 {
            n_sign += 1;
            ok += usize::from(same);
        }
    }
    (near, far, ok as f64 / n_sign.max(1) as f64)
}

/// Queries per second of `value_and_gradient` at random points inside the grid box.
fn query_rate<V: ?Sized + sdf::GridValues>(view: &SdfView<'_, V>, n: usize) -> f64 {
    let lo = view.origin();
    let span = view.voxel_size() * (view.dim() - 1) as f64;
    let mut s = 0x2545_F491_4F6C_DD1Du64;
    let mut next = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let pts: Vec<Point3> = (0..n)
        .map(|_| Point3::new(lo[0] + span * next(), lo[1] + span * next(), lo[2] + span * next()))
        .collect();
    let mut best = f64::INFINITY;
    let mut acc = Vector3::zeros();
    for _ in 0..5 {
        let t = Instant::now();
        for p in &pts {
            let (v, g) = view.value_and_gradient(p);
            acc += g * v;
        }
        best = best.min(t.elapsed().as_secs_f64());
    }
    std::hint::black_box(acc);
    n as f64 / best
}

fn main() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let home = std::env::var("HOME").unwrap_or_default();
    let peers = std::env::var("DEXNET_PEERS")
        .map(PathBuf::from)
        .unwrap_or_else(|_| Path::new(&home).join("peers"));
    let shared = std::env::var("DEXNET_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|_| root.join("../shared"));
    let runs: usize =
        std::env::var("SDF_BENCH_RUNS").ok().and_then(|s| s.parse().ok()).unwrap_or(3);
    let dims = env_list("SDF_BENCH_DIMS", "100,128");
    let threads = env_list("SDF_BENCH_THREADS", "1,2");
    let peer = Peer::find(&peers);
    if peer.is_none() {
        println!(
            "pysdf peer not found under {} (see shared/peers/README.md); dexnet only",
            peers.display()
        );
    }

    let mut meshes: Vec<(String, PathBuf)> = Vec::new();
    for name in ["sphere_20k", "mug"] {
        meshes.push((name.to_string(), peers.join("data").join(format!("{name}.obj"))));
    }
    let mut ycb: Vec<PathBuf> = std::fs::read_dir(shared.join("meshes/ycb"))
        .map(|r| {
            r.filter_map(|e| Some(e.ok()?.path().join("google_16k/textured.obj")))
                .filter(|p| p.exists())
                .collect()
        })
        .unwrap_or_default();
    ycb.sort();
    if let Some(p) = ycb.first() {
        let name = p
            .parent()
            .and_then(|p| p.parent())
            .and_then(|p| p.file_name())
            .unwrap()
            .to_string_lossy();
        meshes.push((format!("ycb_{name}"), p.clone()));
    }

    let tmp = std::env::temp_dir().join(format!("dexnet-bench-sdf-{}.npy", std::process::id()));
    println!(
        "{:<18} {:>7} {:>4} {:>7} {:>11} {:>11} {:>7} {:>13}",
        "mesh", "faces", "dim", "threads", "dexnet s", "pysdf s", "ratio", "|d-pysdf| vx"
    );
    let mut grids: Vec<(String, TriMesh, SdfGrid)> = Vec::new();
    for (name, path) in &meshes {
        let Some(mesh) = read_obj(path) else {
            println!("{name}: {} not found, skipped", path.display());
            continue;
        };
        for &dim in &dims {
            for &t in &threads {
                let (mut ours, mut theirs) = (Vec::new(), Vec::new());
                let mut diff = f64::NAN;
                let mut grid = None;
                for _ in 0..runs {
                    let (s, g) = time_dexnet(&mesh, dim, t);
                    ours.push(s);
                    if let Some((ps, pv)) = peer.as_ref().and_then(|p| p.run(path, dim, t, &tmp)) {
                        theirs.push(ps);
                        if pv.len() == g.values.len() {
                            diff = g
                                .values
                                .iter()
                                .zip(&pv)
                                .map(|(a, b)| (a - b).abs() as f64)
                                .fold(0.0, f64::max)
                                / g.voxel_size;
                        }
                    }
                    grid = Some(g);
                }
                let (o, p) = (median(&mut ours), median(&mut theirs));
                println!(
                    "{:<18} {:>7} {:>4} {:>7} {:>11.4} {:>11.4} {:>7.1} {:>13.3}",
                    name,
                    mesh.faces.len(),
                    dim,
                    t,
                    o,
                    p,
                    p / o,
                    diff
                );
                if dim == dims[0] && t == threads[0] {
                    grids.push((name.clone(), mesh.clone(), grid.unwrap()));
                }
            }
        }
    }
    let _ = std::fs::remove_file(&tmp);

    println!("\naccuracy against brute force (3000 sample cells, voxels)");
    println!(
        "{:<18} {:>4} {:>12} {:>12} {:>12}",
        "mesh", "dim", "near max", "far max", "sign agree"
    );
    for (name, mesh, g) in &grids {
        let (near, far, sign) = accuracy(mesh, g, 3000);
        println!("{:<18} {:>4} {:>12.5} {:>12.4} {:>12.5}", name, g.dim, near, far, sign);
    }

    if let Some((_, _, g)) = grids.first() {
        let n = 2_000_000;
        let plain = query_rate(&g.view(), n);
        let bytes = rkyv::to_bytes::<rkyv::rancor::Error>(&g.values).unwrap();
        let archived =
            rkyv::access::<rkyv::Archived<Vec<f32>>, rkyv::rancor::Error>(&bytes).unwrap();
        let view = SdfView::new(g.dim, g.origin, g.voxel_size, archived.as_slice()).unwrap();
        let arch = query_rate(&view, n);
        println!(
            "\nvalue_and_gradient at random points in a {}^3 grid, one thread: {:.1} M/s on [f32], {:.1} M/s on archived [f32_ule]",
            g.dim,
            plain / 1e6,
            arch / 1e6
        );
    }
}

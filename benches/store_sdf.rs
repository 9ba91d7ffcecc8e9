//! Zero-copy SDF reads straight from the database: how long opening one object's grid takes
//! (read transaction, lookup, validation, view) and how many value+gradient queries per second
//! one core answers through that view, next to h5py reading a Dex-Net-style HDF5 database
//! (`../shared/peers/h5_peer.py`) in the same run.
//!
//! ```sh
//! cargo bench --bench store_sdf        # peer: cp -r ../shared/peers ~/peers && ~/peers/setup.sh
//! ```

use std::process::Command;
use std::time::Instant;

use dexnet::math::Point3;
use dexnet::pipeline::options::BuildOptions;
use dexnet::pipeline::{self, Quiet, discover::Layout, import};
use dexnet::store::{Access, Store};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let dir = std::env::temp_dir().join(format!("dexnet-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let db = dir.join("bench.redb");
    let _ = std::fs::remove_file(&db);
    {
        let store = Store::create(&db).unwrap();
        let opts = import::ImportOptions {
            layout: Layout::Flat,
            discover: Default::default(),
            replace: false,
            skip_duplicates: false,
        };
        let meshes = root.join("fixtures/meshes");
        import::run(&store, &[meshes], &opts, &Quiet).unwrap();
        let b = BuildOptions { stages: Some(vec!["sdf".into()]), ..Default::default() };
        pipeline::build::run(&store, &b, &Quiet).unwrap();
    }
    let store = Store::open(&db, Access::Read).unwrap();
    let keys = store.read().unwrap().sdfs().unwrap().keys().unwrap();
    let dim = {
        let r = store.read().unwrap();
        let t = r.sdfs().unwrap();
        let g = t.get(&keys[0]).unwrap().unwrap();
        g.record().unwrap().params.dim.to_native()
    };

    // Open: a fresh read transaction, the table, the lookup, validation and the view.
    let mut opens = Vec::new();
    let mut sink = 0.0;
    for round in 0..5 {
        let n = 2000;
        let t0 = Instant::now();
        for i in 0..n {
            let r = store.read().unwrap();
            let t = r.sdfs().unwrap();
            let g = t.get(&keys[(i + round) % keys.len()]).unwrap().unwrap();
            let rec = g.record().unwrap();
            let view = rec.view().unwrap();
            sink += view.value(&Point3::origin());
        }
        opens.push(t0.elapsed().as_secs_f64() / n as f64);
    }

    // Queries: value and gradient at random points inside the grid box, one thread.
    let r = store.read().unwrap();
    let t = r.sdfs().unwrap();
    let g = t.get(&keys[0]).unwrap().unwrap();
    let rec = g.record().unwrap();
    let view = rec.view().unwrap();
    let o = view.origin();
    let span = view.voxel_size() * (dim - 1) as f64;
    let mut state = 0x2545F4914F6CDD1Du64;
    let mut rnd = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let points: Vec<Point3> = (0..1_000_000)
        .map(|_| Point3::new(o[0] + span * rnd(), o[1] + span * rnd(), o[2] + span * rnd()))
        .collect();
    let mut rates = Vec::new();
    for _ in 0..5 {
        let t0 = Instant::now();
        for p in &points {
            let (v, gr) = view.value_and_gradient(p);
            sink += v + gr.x;
        }
        rates.push(points.len() as f64 / t0.elapsed().as_secs_f64());
    }
    println!("grid {dim}^3 ({} objects), bytes per grid {}", keys.len(), g.len_bytes());
    let open = median(opens);
    println!(
        "open one grid from the database (read txn + lookup + validate + view): {:.2} us median",
        open * 1e6
    );
    println!(
        "value+gradient through the archived view, 1 thread: {:.1} M queries/s median",
        median(rates) / 1e6
    );

    let peers = std::env::var("DEXNET_PEERS")
        .unwrap_or_else(|_| format!("{}/peers", std::env::var("HOME").unwrap_or_default()));
    let py = format!("{peers}/.venv/bin/python");
    match Command::new(&py)
        .arg(format!("{peers}/h5_peer.py"))
        .arg("--out")
        .arg(dir.join("peer.hdf5"))
        .output()
    {
        Ok(out) if out.status.success() => {
            let line = String::from_utf8_lossy(&out.stdout);
            let doc: serde_json::Value = serde_json::from_str(line.trim()).unwrap_or_default();
            let per_read = doc["read_sdf_seconds"].as_f64().unwrap_or(f64::NAN)
                / doc["reads"].as_f64().unwrap_or(1000.0);
            println!(
                "h5py peer: one 32^3 SDF read {:.1} us; dexnet opens a {dim}^3 grid {:.0}x faster",
                per_read * 1e6,
                per_read / open
            );
        }
        _ => println!(
            "h5py peer not run ({py} missing: cp -r ../shared/peers ~/peers && ~/peers/setup.sh)"
        ),
    }
    std::hint::black_box(sink);
    let _ = std::fs::remove_dir_all(&dir);
}

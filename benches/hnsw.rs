//! Similarity-index benchmark: `dexnet::embed::hnsw::Index` against hnswlib
//! (`shared/peers/hnsw_peer.py`, M=16, ef_construction=200) on the peers' vectors, at the same
//! `ef` values, in the same run. A plain `main` (no criterion) so each figure is printed next to
//! the peer's.
//!
//! ```sh
//! cp -r ../shared/peers ~/peers && ~/peers/setup.sh      # once; hnsw_peer.py writes the data
//! cargo bench --bench hnsw
//! ```
//!
//! For each N (default 10,000 and 100,000, D = 100) it reads `data/vectors_N_100.f32`,
//! `queries_N_100.f32` and `gt_N_100.i32` (running `hnsw_peer.py N 100` first if they are
//! missing), builds the index with one-at-a-time inserts on one thread, serialises and reloads it,
//! then for every `ef` times the 1,000 queries (k = 10, one thread) on the reloaded index and runs
//! the peer with `--ef EF --threads 1`, alternating the two. Recall@10 is `|found ∩ gt| / 10`,
//! averaged, as the peers README asks. A second table interpolates both sweeps to equal recall,
//! which is the fair comparison. The peer rebuilds its index on every run; with dexnet's own
//! one-thread build of 100,000 items (about 4.5 minutes, `hnsw_rs`'s insertion) the whole run takes
//! about 10 minutes on an idle 2-core machine.
//!
//! Environment: `DEXNET_PEERS` (default `~/peers`), `HNSW_BENCH_N` (default `10000,100000`),
//! `HNSW_BENCH_EF` (default `32,64,128,192,256,384` up to 20,000 items, `64,256,512,1024,1536`
//! above), `HNSW_BENCH_PEER_EF` (the `ef` values the peer runs at, default the same list; `none`
//! skips the peer), `HNSW_BENCH_RUNS` (runs per side and `ef`, default 3 up to 20,000 items and 1
//! above; medians are reported, and each dexnet run is itself the median of five passes),
//! `HNSW_BENCH_BATCH` (set to 1 to also time `insert_batch` on all rayon threads).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use dexnet::embed::hnsw::{Index, IndexParams};

const D: usize = 100;
const K: usize = 10;

fn env_list(name: &str, default: &str) -> Vec<usize> {
    std::env::var(name)
        .unwrap_or_else(|_| default.to_string())
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect()
}

fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() { f64::NAN } else { v[v.len() / 2] }
}

fn read_f32(path: &Path) -> Option<Vec<f32>> {
    let b = std::fs::read(path).ok()?;
    Some(b.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect())
}

fn read_i32(path: &Path) -> Option<Vec<i32>> {
    let b = std::fs::read(path).ok()?;
    Some(b.chunks_exact(4).map(|c| i32::from_le_bytes(c.try_into().unwrap())).collect())
}

/// One hnswlib run's figures (a JSON line from `hnsw_peer.py`).
struct PeerRun {
    inserts_per_second: f64,
    queries_per_second: f64,
    recall: f64,
}

struct Peer {
    python: PathBuf,
    script: PathBuf,
}

fn json_number(text: &str, key: &str) -> Option<f64> {
    text.split(&format!("\"{key}\": ")).nth(1)?.split([',', '}']).next()?.trim().parse().ok()
}

impl Peer {
    fn find(dir: &Path) -> Option<Peer> {
        let python = dir.join(".venv/bin/python");
        let script = dir.join("hnsw_peer.py");
        (python.exists() && script.exists()).then_some(Peer { python, script })
    }

    fn run(&self, n: usize, ef: usize) -> Option<PeerRun> {
        let o = Command::new(&self.python)
            .arg(&self.script)
            .args([n.to_string(), D.to_string()])
            .args(["--ef", &ef.to_string(), "--threads", "1"])
            .output()
            .ok()?;
        let text = String::from_utf8_lossy(&o.stdout);
        Some(PeerRun {
            inserts_per_second: json_number(&text, "inserts_per_second")?,
            queries_per_second: json_number(&text, "queries_per_second")?,
            recall: json_number(&text, "recall")?,
        })
    }
}

struct Data {
    vectors: Vec<f32>,
    queries: Vec<f32>,
    gt: Vec<i32>,
}

fn load_data(peers: &Path, peer: Option<&Peer>, n: usize) -> Option<Data> {
    let dir = peers.join("data");
    let tag = format!("{n}_{D}");
    let paths = [
        dir.join(format!("vectors_{tag}.f32")),
        dir.join(format!("queries_{tag}.f32")),
        dir.join(format!("gt_{tag}.i32")),
    ];
    if !paths.iter().all(|p| p.exists()) {
        // The peer writes the data files (and the exact neighbours) on its first run.
        peer?.run(n, 64)?;
    }
    let data = Data {
        vectors: read_f32(&paths[0])?,
        queries: read_f32(&paths[1])?,
        gt: read_i32(&paths[2])?,
    };
    (data.vectors.len() == n * D && data.gt.len() * D == data.queries.len() * K).then_some(data)
}

/// One timed pass over all queries: (queries per second, median latency in µs, recall@10).
fn query_pass(index: &Index, data: &Data, ef: usize) -> (f64, f64, f64) {
    let nq = data.queries.len() / D;
    let mut lat = Vec::with_capacity(nq);
    let mut found = Vec::with_capacity(nq);
    let t = Instant::now();
    for q in data.queries.chunks_exact(D) {
        let t1 = Instant::now();
        let r = index.search_with_ef(q, K, ef);
        lat.push(t1.elapsed().as_secs_f64());
        found.push(r);
    }
    let total = t.elapsed().as_secs_f64();
    let mut hits = 0usize;
    for (i, r) in found.iter().enumerate() {
        let gt = &data.gt[i * K..(i + 1) * K];
        hits += r.iter().filter(|(id, _)| gt.contains(&(*id as i32))).count();
    }
    (nq as f64 / total, median(&lat) * 1e6, hits as f64 / (nq * K) as f64)
}

/// Queries per second at `target` recall, interpolating between the two sweep points around it
/// (linear in recall, geometric in q/s); `None` when the sweep does not reach it.
fn at_recall(curve: &[(f64, f64)], target: f64) -> Option<f64> {
    let mut c = curve.to_vec();
    c.sort_by(|a, b| a.0.total_cmp(&b.0));
    let hi = c.iter().position(|p| p.0 >= target)?;
    if hi == 0 {
        return (c[0].0 >= target).then_some(c[0].1);
    }
    let (a, b) = (c[hi - 1], c[hi]);
    let t = if b.0 > a.0 { (target - a.0) / (b.0 - a.0) } else { 1.0 };
    Some((a.1.ln() + t * (b.1.ln() - a.1.ln())).exp())
}

fn main() {
    let peers = std::env::var_os("DEXNET_PEERS")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(std::env::var("HOME").unwrap_or_default()).join("peers"));
    let peer = Peer::find(&peers);
    if peer.is_none() {
        eprintln!(
            "hnswlib peer not found under {} (run peers/setup.sh); dexnet figures only",
            peers.display()
        );
    }
    let ns = env_list("HNSW_BENCH_N", "10000,100000");
    let batch = std::env::var("HNSW_BENCH_BATCH").is_ok_and(|v| v == "1");
    let params = IndexParams::default();
    println!(
        "# hnsw: dexnet (hnsw_rs graph, m={}, ef_construction={}) vs hnswlib (M=16, ef_construction=200), D={D}, k={K}, 1 thread",
        params.m, params.ef_construction
    );
    for &n in &ns {
        // Recall 0.95 needs ef near 140 at 10,000 items and near 1,100 at 100,000.
        let default_efs =
            if n <= 20_000 { "32,64,128,192,256,384" } else { "64,256,512,1024,1536" };
        let efs = env_list("HNSW_BENCH_EF", default_efs);
        // A peer run rebuilds its index: a few seconds at 10,000 items, about a minute at 100,000.
        let runs = env_list("HNSW_BENCH_RUNS", if n <= 20_000 { "3" } else { "1" })
            .first()
            .copied()
            .unwrap_or(1)
            .max(1);
        let peer_efs = match std::env::var("HNSW_BENCH_PEER_EF").as_deref() {
            Ok("none") => Vec::new(),
            Ok(_) => env_list("HNSW_BENCH_PEER_EF", ""),
            Err(_) => efs.clone(),
        };
        let Some(data) = load_data(&peers, peer.as_ref(), n) else {
            eprintln!(
                "no data for N={n} under {}/data (run hnsw_peer.py {n} {D})",
                peers.display()
            );
            continue;
        };
        // Build: one insert at a time on this thread.
        let t = Instant::now();
        let mut index = Index::new(D, params);
        for (i, v) in data.vectors.chunks_exact(D).enumerate() {
            index.insert(i as u64, v).expect("insert");
        }
        let build_s = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let _ = index.search(&data.queries[..D], K); // builds the search snapshot
        let snapshot_s = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let bytes = index.to_bytes();
        let to_bytes_s = t.elapsed().as_secs_f64();
        let mut from_bytes = Vec::new();
        let mut loaded = None;
        for _ in 0..3 {
            let t = Instant::now();
            let l = Index::from_bytes(&bytes).expect("from_bytes");
            from_bytes.push(t.elapsed().as_secs_f64());
            loaded = Some(l);
        }
        let loaded = loaded.expect("loaded");
        drop(index);
        println!("\n## N = {n}");
        println!(
            "dexnet build: {build_s:.2} s ({:.0} inserts/s, one thread) + search snapshot {:.1} ms",
            n as f64 / build_s,
            snapshot_s * 1e3
        );
        println!(
            "to_bytes: {:.1} MB in {:.1} ms; from_bytes: {:.1} ms (median of 3)",
            bytes.len() as f64 / 1e6,
            to_bytes_s * 1e3,
            median(&from_bytes) * 1e3
        );
        let t = Instant::now();
        let mut grown = Index::from_bytes(&bytes).expect("from_bytes");
        grown.insert(u64::MAX, &data.queries[..D]).expect("insert after reload");
        println!(
            "first insert after from_bytes (rebuilds the hnsw_rs graph): {:.2} s",
            t.elapsed().as_secs_f64()
        );
        drop(grown);
        if batch {
            let items: Vec<(u64, Vec<f32>)> = data
                .vectors
                .chunks_exact(D)
                .enumerate()
                .map(|(i, v)| (i as u64, v.to_vec()))
                .collect();
            let t = Instant::now();
            let mut b = Index::new(D, params);
            b.insert_batch(&items).expect("insert_batch");
            let s = t.elapsed().as_secs_f64();
            let (_, _, r) = query_pass(&b, &data, 64);
            println!(
                "insert_batch on {} rayon threads: {s:.2} s ({:.0} inserts/s), recall@10 at ef 64: {r:.3}",
                rayon::current_num_threads(),
                n as f64 / s
            );
        }
        // Warm the per-thread scratch and caches once.
        let _ = query_pass(&loaded, &data, efs.first().copied().unwrap_or(64));
        let mut peer_build = Vec::new();
        let (mut ours_curve, mut peer_curve) = (Vec::new(), Vec::new());
        println!(
            "\n| ef | dexnet recall@10 | dexnet q/s | dexnet p50 µs | hnswlib recall@10 | hnswlib q/s | q/s ratio dexnet/hnswlib |"
        );
        println!("|---:|---:|---:|---:|---:|---:|---:|");
        for &ef in &efs {
            let (mut ours_qps, mut ours_lat, mut ours_rec) = (Vec::new(), Vec::new(), 0.0);
            let (mut peer_qps, mut peer_rec) = (Vec::new(), Vec::new());
            for _ in 0..runs {
                // Five passes per run (a pass is well under a second): their median.
                let passes: Vec<(f64, f64, f64)> =
                    (0..5).map(|_| query_pass(&loaded, &data, ef)).collect();
                ours_qps.push(median(&passes.iter().map(|p| p.0).collect::<Vec<_>>()));
                ours_lat.push(median(&passes.iter().map(|p| p.1).collect::<Vec<_>>()));
                ours_rec = passes[0].2;
                if let (Some(p), true) = (peer.as_ref(), peer_efs.contains(&ef))
                    && let Some(r) = p.run(n, ef)
                {
                    peer_qps.push(r.queries_per_second);
                    peer_rec.push(r.recall);
                    peer_build.push(r.inserts_per_second);
                }
            }
            let (pq, pr) = (median(&peer_qps), median(&peer_rec));
            ours_curve.push((ours_rec, median(&ours_qps)));
            if !pq.is_nan() {
                peer_curve.push((pr, pq));
            }
            let fmt = |x: f64, p: usize| {
                if x.is_nan() { "-".to_string() } else { format!("{x:.p$}") }
            };
            println!(
                "| {ef} | {ours_rec:.3} | {:.0} | {:.0} | {} | {} | {} |",
                median(&ours_qps),
                median(&ours_lat),
                fmt(pr, 3),
                fmt(pq, 0),
                fmt(median(&ours_qps) / pq, 2)
            );
        }
        if !peer_curve.is_empty() {
            println!(
                "\nAt equal recall (q/s interpolated along each ef sweep, log-linear in q/s):\n"
            );
            println!("| recall@10 | dexnet q/s | hnswlib q/s | ratio dexnet/hnswlib |");
            println!("|---:|---:|---:|---:|");
            for target in [0.90, 0.95, 0.98] {
                let (o, p) = (at_recall(&ours_curve, target), at_recall(&peer_curve, target));
                let fmt = |x: Option<f64>| x.map_or("-".to_string(), |x| format!("{x:.0}"));
                let ratio = match (o, p) {
                    (Some(o), Some(p)) => format!("{:.2}", o / p),
                    _ => "-".to_string(),
                };
                println!("| {target:.2} | {} | {} | {ratio} |", fmt(o), fmt(p));
            }
        }
        if !peer_build.is_empty() {
            println!(
                "\nhnswlib build: {:.0} inserts/s (median of {} runs, one thread); dexnet/hnswlib build ratio {:.2}",
                median(&peer_build),
                peer_build.len(),
                (n as f64 / build_s) / median(&peer_build)
            );
        }
    }
}

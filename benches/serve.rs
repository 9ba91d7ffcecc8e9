//! The viewer's speed target (issue 16): the object page of a 16k-face YCB object with 250
//! grasps is interactive within 500 ms of the request. Headless Chromium (the same driver as
//! `tests/serve.rs`) loads the page five times; the figure is the page's own
//! `performance.now()` at its first frame with the mesh and grasps drawn (time since the
//! navigation's request), cold (first load) and warm (median of the rest). The peer, measured in
//! the same run, is how one looked at an object before: `dexnet render KEY` as a whole process.
//!
//!   cargo bench --bench serve                  # builds ../shared/meshes/ycb with the Panda
//!   DEXNET_BENCH_DB=FILE KEY=ycb/banana cargo bench --bench serve

#[path = "../tests/browser.rs"]
mod browser;

use std::io::BufRead;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Instant;

fn dexnet(db: &std::path::Path, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_dexnet")).arg("--db").arg(db).args(args).output().unwrap()
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let dir = tempfile::tempdir().unwrap();
    let db = match std::env::var_os("DEXNET_BENCH_DB") {
        Some(p) => PathBuf::from(p),
        None => {
            let db = dir.path().join("ycb.redb");
            let ycb = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/meshes/ycb");
            assert!(dexnet(&db, &["init"]).status.success());
            assert!(dexnet(&db, &["import", ycb.to_str().unwrap()]).status.success());
            let o = dexnet(
                &db,
                &["build", "--gripper", "panda", "--stages", "sdf,grasps,quality,approaches"],
            );
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            db
        }
    };
    let key = std::env::var("KEY").unwrap_or_else(|_| "ycb/masterchefcan".into());
    let show: serde_json::Value =
        serde_json::from_slice(&dexnet(&db, &["show", &key, "--json"]).stdout).unwrap();
    println!("object {key}: {} faces, {} grasps", show["faces"], show["num_grasps"]);
    let mut child = Command::new(env!("CARGO_BIN_EXE_dexnet"))
        .arg("--db")
        .arg(&db)
        .args(["serve", "--port", "0"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
    let base = line
        .split_whitespace()
        .find(|w| w.starts_with("http://"))
        .unwrap()
        .trim_end_matches('/')
        .to_string();
    let Some(mut b) = browser::Browser::launch(1280, 900) else {
        println!("no chromium: apt-get install chromium");
        let _ = child.kill();
        let _ = child.wait();
        return;
    };
    let url = format!("{base}/object?key={}", key.replace('/', "%2F"));
    let mut times = Vec::new();
    for _ in 0..5 {
        b.navigate("about:blank");
        b.navigate(&url);
        b.wait_for(
            "window.__dexnet && window.__dexnet.ready && window.__dexnet.page === 'object'",
            60,
        );
        times.push(b.eval("window.__dexnet.firstRenderMs").as_f64().unwrap());
    }
    let cold = times[0];
    let warm = median(&mut times[1..].to_vec());
    let out = dir.path().join("render.png");
    let mut render = Vec::new();
    for _ in 0..3 {
        let t = Instant::now();
        let o = dexnet(&db, &["render", &key, "--out", out.to_str().unwrap(), "--force"]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        render.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let render = median(&mut render);
    println!(
        "object page, first frame with mesh and grasps: cold {cold:.0} ms, warm median {warm:.0} ms (target 500 ms: {:.2}x of it)",
        warm / 500.0
    );
    println!(
        "peer, `dexnet render {key}` (one PNG, whole process): median {render:.0} ms; render / viewer = {:.2}",
        render / warm
    );
    drop(b);
    let _ = child.kill();
    let _ = child.wait();
}

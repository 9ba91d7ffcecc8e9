//! `dexnet serve` (issue 16): the pages in a real browser (headless Chromium over the DevTools
//! protocol: the table lists the fixture objects, the object page the right grasps, the 3-D
//! canvas is drawn and shows the best grasp's colour, the plan view agrees with `dexnet plan`),
//! hostile requests (clear statuses, nothing panics, the database digest unchanged), 32
//! concurrent clients, and a build while the viewer is open.
//!
//! The screenshots land in `target/serve-screenshots/` (the README's is
//! `fixtures/screenshots/object.png`, refreshed by `DEXNET_SCREENSHOTS=fixtures/screenshots`).

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::browser::{Browser, rgb_pixels};
use crate::common::*;

const SMALL: [&str; 6] = ["--grasps", "24", "--samples", "10", "--sdf-dim", "40"];

/// One database of the fixture meshes, built once for every test here (all stages, the Panda).
fn built() -> &'static Path {
    static DB: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &DB.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let db = dir.path().join("serve.redb");
        assert!(run_dexnet(&db, &["init"]).status.success());
        let meshes = fixtures().join("meshes");
        let o = run_dexnet(&db, &["import", meshes.to_str().unwrap()]);
        assert!(o.status.success(), "{}", stderr(&o));
        let mut args = vec!["build", "--gripper", "panda"];
        args.extend(SMALL);
        let o = run_dexnet(&db, &args);
        assert!(o.status.success(), "{}", stderr(&o));
        (dir, db)
    })
    .1
}

/// A running `dexnet serve` on a free port, killed on drop.
struct Server {
    child: Child,
    pub base: String,
}

impl Server {
    fn start(db: &Path, extra: &[&str]) -> Server {
        let mut child = Command::new(env!("CARGO_BIN_EXE_dexnet"))
            .arg("--db")
            .arg(db)
            .args(["serve", "--port", "0"])
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
        let url = line
            .split_whitespace()
            .find(|w| w.starts_with("http://"))
            .unwrap_or_else(|| panic!("no URL in {line:?}"));
        Server { child, base: url.trim_end_matches('/').to_string() }
    }

    fn addr(&self) -> &str {
        self.base.trim_start_matches("http://")
    }

    fn pid(&self) -> u32 {
        self.child.id()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// One HTTP/1.1 request on its own connection: status and body.
fn get(addr: &str, target: &str) -> (u16, Vec<u8>) {
    raw(addr, &format!("GET {target} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n"))
}

fn raw(addr: &str, request: &str) -> (u16, Vec<u8>) {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
    s.write_all(request.as_bytes()).unwrap();
    let mut buf = Vec::new();
    s.read_to_end(&mut buf).unwrap();
    let head_end = buf.windows(4).position(|w| w == b"\r\n\r\n").expect("a response head");
    let head = String::from_utf8_lossy(&buf[..head_end]).to_string();
    let status: u16 = head.split_whitespace().nth(1).and_then(|s| s.parse().ok()).unwrap();
    (status, buf[head_end + 4..].to_vec())
}

fn get_json(addr: &str, target: &str) -> Value {
    let (status, body) = get(addr, target);
    assert_eq!(status, 200, "{target}: {}", String::from_utf8_lossy(&body));
    serde_json::from_slice(&body).unwrap()
}

fn digest(db: &Path) -> String {
    let o = run_dexnet(db, &["check", "--digest"]);
    assert!(o.status.success(), "{}", stderr(&o));
    stdout(&o)
}

fn screenshot_dir() -> PathBuf {
    let d = std::env::var_os("DEXNET_SCREENSHOTS")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("target/serve-screenshots"));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The browser, or a skip line (a failure under CI, which installs Chromium).
fn browser() -> Option<Browser> {
    let b = Browser::launch(1280, 900);
    if b.is_none() {
        let msg =
            "serve: no chromium on this machine (apt-get install chromium), browser test skipped";
        assert!(std::env::var_os("CI").is_none(), "{msg}, and CI must run it");
        eprintln!("{msg}");
    }
    b
}

#[test]
fn the_pages_render_in_a_real_browser() {
    let db = built();
    let ls = json(&run_dexnet(db, &["ls", "--json"]));
    let mut keys: Vec<String> = ls["objects"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o["key"].as_str().unwrap().into())
        .collect();
    keys.sort();
    let exp = tempfile::tempdir().unwrap();
    let o = run_dexnet(
        db,
        &["experiment", "--test", "3", "--validation", "3", "--trials", "2", "--iterations", "40"]
            .into_iter()
            .chain(["--out", exp.path().to_str().unwrap()])
            .collect::<Vec<_>>(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let server = Server::start(db, &["--experiment", exp.path().to_str().unwrap()]);
    let Some(b) = browser() else { return };
    // Headless Chromium's renderer occasionally dies or stalls under SwiftShader on a loaded
    // 2-core machine ("Render process gone"); one fresh browser retries the whole visit, so a
    // real failure still fails (twice), with the first failure printed.
    let first = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        visit_pages(b, &server, db, &keys, &ls, exp.path())
    }));
    if let Err(e) = first {
        let why = e
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_default();
        eprintln!("serve: the browser visit failed once ({why}); retrying with a fresh browser");
        let b = browser().expect("the browser started once");
        visit_pages(b, &server, db, &keys, &ls, exp.path());
    }
}

fn visit_pages(
    mut b: Browser,
    server: &Server,
    db: &Path,
    keys: &[String],
    ls: &Value,
    exp: &Path,
) {
    let shots = screenshot_dir();

    // The dataset page: every fixture object in the table, in key order.
    b.navigate(&format!("{}/", server.base));
    b.wait_for("window.__dexnet.ready && window.__dexnet.page === 'dataset'", 60);
    let rows = b.eval("[...document.querySelectorAll('#rows tr')].map(r => r.dataset.key)");
    let rows: Vec<String> = serde_json::from_value(rows).unwrap();
    assert_eq!(rows, keys, "the table lists the database's objects in key order");
    let total = b.eval("document.getElementById('stats').textContent");
    assert!(total.as_str().unwrap().contains(&format!("{}objects", keys.len())), "{total}");
    // Sorting by best P_F, descending (two clicks), puts the best object first.
    b.eval("document.querySelector('th[data-sort=best_pf]').click()");
    b.wait_for("document.querySelector('th[data-sort=best_pf]').classList.contains('sorted')", 30);
    b.eval("document.querySelector('th[data-sort=best_pf]').click()");
    b.wait_for("document.querySelector('th[data-sort=best_pf]').classList.contains('desc')", 30);
    let best_first = ls["objects"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|o| o["best_pf"].is_number())
        .max_by(|a, c| {
            a["best_pf"]
                .as_f64()
                .unwrap()
                .total_cmp(&c["best_pf"].as_f64().unwrap())
                .then_with(|| c["key"].as_str().unwrap().cmp(a["key"].as_str().unwrap()))
        })
        .unwrap()["key"]
        .clone();
    let first = b.wait_for(
        &format!("document.querySelector('#rows tr').dataset.key === {best_first} && document.querySelector('#rows tr').dataset.key"),
        30,
    );
    assert_eq!(first, best_first);
    // Filtering by a key substring.
    b.eval("const q = document.getElementById('q'); q.value = 'mug'; q.dispatchEvent(new Event('input'))");
    b.wait_for("document.querySelectorAll('#rows tr').length === 1", 30);
    std::fs::write(shots.join("dataset.png"), b.screenshot()).unwrap();

    // The object page of the mug: its grasps, the best one selected, the canvas drawn.
    let key = keys.iter().find(|k| k.contains("mug")).unwrap().clone();
    let show = json(&run_dexnet(db, &["show", &key, "--json"]));
    b.navigate(&format!("{}/object?key={}", server.base, key.replace('/', "%2F")));
    b.wait_for("window.__dexnet.ready && window.__dexnet.page === 'object'", 60);
    assert_eq!(b.eval("window.__dexnet.errors.length"), 0);
    assert_eq!(b.eval("window.__dexnet.grasps"), show["num_grasps"]);
    let shown = b.eval("window.__dexnet.shown").as_u64().unwrap();
    assert_eq!(shown, show["num_grasps"].as_u64().unwrap().min(50));
    let info = b.eval("document.getElementById('grasp-info').textContent");
    let best = show["best_pf"].as_f64().unwrap();
    assert!(info.as_str().unwrap().contains(&format!("P_F{best:.3}")), "{info} lacks {best:.3}");
    assert!(info.as_str().unwrap().contains("free approaches"), "{info}");
    // The SDF slice and the similar objects' strip.
    b.wait_for("document.querySelectorAll('#similar a').length > 0", 60);
    let similar: Vec<String> = serde_json::from_value(
        b.eval("[...document.querySelectorAll('#similar a')].map(a => a.dataset.key)"),
    )
    .unwrap();
    let cli = json(&run_dexnet(db, &["similar", &key, "-k", "8", "--json"]));
    let cli: Vec<String> = cli["neighbors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n["key"].as_str().unwrap().into())
        .collect();
    assert_eq!(similar, cli, "the strip shows `dexnet similar`'s neighbours");
    b.wait_for(
        "[...document.querySelectorAll('#similar img')].every(i => i.complete && i.naturalWidth === 128)",
        60,
    );
    let canvas = b.eval("(() => { const r = document.querySelector('#view canvas').getBoundingClientRect(); return [r.left, r.top, r.width, r.height]; })()");
    let top_color: Vec<u8> = serde_json::from_value(b.eval("window.__dexnet.topColor")).unwrap();
    let png = b.screenshot();
    std::fs::write(shots.join("object.png"), &png).unwrap();
    let (px, w, _) = rgb_pixels(&png);
    let c: Vec<f64> = serde_json::from_value(canvas).unwrap();
    let (x0, y0, cw, ch) = (c[0] as u32, c[1] as u32, c[2] as u32, c[3] as u32);
    let mut lum = Vec::new();
    let mut near_top = 0;
    for y in y0..y0 + ch {
        for x in x0..x0 + cw {
            let p = px[(y * w + x) as usize];
            lum.push(0.299 * f64::from(p[0]) + 0.587 * f64::from(p[1]) + 0.114 * f64::from(p[2]));
            let d: i32 = (0..3).map(|k| (i32::from(p[k]) - i32::from(top_color[k])).abs()).sum();
            if d <= 24 {
                near_top += 1;
            }
        }
    }
    let mean = lum.iter().sum::<f64>() / lum.len() as f64;
    let sd = (lum.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / lum.len() as f64).sqrt();
    let lit = lum.iter().filter(|&&l| l > 90.0).count();
    assert!(
        sd > 10.0 && lit > 2000,
        "the 3-D view looks blank: luminance sd {sd:.1}, {lit} lit pixels"
    );
    assert!(
        near_top > 30,
        "the best grasp's colour {top_color:?} appears in {near_top} pixels only"
    );
    eprintln!(
        "serve: object page first render {} ms (DOM timing, this machine, debug build)",
        b.eval("Math.round(window.__dexnet.firstRenderMs)")
    );

    // The plan view returns what `dexnet plan` does, and selects its best grasp.
    b.eval("document.getElementById('plan-iterations').value = 300; document.getElementById('plan-run').click()");
    let planned = b.wait_for("window.__dexnet.plan", 120);
    let cli =
        json(&run_dexnet(db, &["plan", &key, "--iterations", "300", "--seed", "0", "--json"]));
    assert_eq!(planned["grasps"][0]["id"], cli["grasps"][0]["id"]);
    assert_eq!(planned["curve"].as_array().unwrap().last().unwrap()["iteration"], 300);
    let sel = b.eval("document.getElementById('grasp-info').dataset.grasp");
    assert_eq!(sel.as_str().unwrap(), cli["grasps"][0]["id"].to_string());
    assert!(
        b.eval("document.querySelectorAll('svg.curve polyline').length").as_u64().unwrap() >= 1
    );

    // The experiment page shows the experiment's plots.
    b.navigate(&format!("{}/experiment", server.base));
    b.wait_for("window.__dexnet.ready && window.__dexnet.page === 'experiment'", 60);
    let n_plots = b.wait_for(
        "(() => { const i = [...document.querySelectorAll('#plots img')]; return i.length > 0 && i.every(x => x.complete && x.naturalWidth > 0) && i.length; })()",
        60,
    );
    let on_disk = std::fs::read_dir(exp)
        .unwrap()
        .filter(|e| {
            let n = e.as_ref().unwrap().file_name().into_string().unwrap();
            n.ends_with(".svg") || n.ends_with(".png")
        })
        .count();
    assert_eq!(n_plots.as_u64().unwrap() as usize, on_disk);
    std::fs::write(shots.join("experiment.png"), b.screenshot()).unwrap();
}

#[test]
fn hostile_requests_get_a_status_and_change_nothing() {
    let db = built();
    let before = digest(db);
    let server = Server::start(db, &[]);
    let a = server.addr();
    let key = "formats%2Fcube";
    let ls = json(&run_dexnet(db, &["ls", "--json"]));
    let real = ls["objects"][0]["key"].as_str().unwrap().replace('/', "%2F");
    assert_eq!(get(a, &format!("/api/object?key={real}")).0, 200);
    for (target, want) in [
        ("/nope", 404),
        ("/api/nope", 404),
        (&*format!("/api/object?key={key}nope"), 404),
        ("/api/object", 400),
        ("/api/object?key=..", 400),
        ("/api/object?key=%2e%2e%2Fetc%2Fpasswd", 400),
        ("/api/object?key=a%00b", 400),
        ("/api/object?key=%zz", 400),
        ("/api/object?key=%ff%fe", 400),
        ("/%2e%2e/%2e%2e/etc/passwd", 404),
        ("/assets/..%2F..%2FCargo.toml", 404),
        (&*format!("/api/object?key={}", "a".repeat(600)), 400),
        (&*format!("/api/similar?key={real}&k=1000000"), 400),
        (&*format!("/api/plan?key={real}&iterations=1000000000"), 400),
        (&*format!("/api/plan?key={real}&policy=greedy"), 400),
        (&*format!("/api/sdf?key={real}&axis=3"), 400),
        (&*format!("/api/sdf?key={real}&index=99999"), 400),
        ("/api/objects?limit=0", 400),
        ("/api/objects?sort=evil", 400),
        ("/api/objects?offset=-1", 400),
        (&*format!("/api/thumbnail?key={real}&size=100000"), 400),
        ("/api/experiment", 404),
        ("/api/experiment/file?name=..%2FCargo.toml", 404),
        (&*format!("/api/object?key={real}&key={real}"), 400),
    ] {
        let (status, body) = get(a, target);
        assert_eq!(status, want, "{target}: {}", String::from_utf8_lossy(&body));
        let doc: Value =
            serde_json::from_slice(&body).unwrap_or_else(|_| panic!("{target}: not JSON"));
        assert!(doc["error"].as_str().is_some_and(|e| !e.is_empty()), "{target}: {doc}");
    }
    let (status, _) = raw(
        a,
        "POST /api/objects HTTP/1.1\r\nHost: x\r\nContent-Length: 2\r\nConnection: close\r\n\r\nhi",
    );
    assert_eq!(status, 405);
    let long = format!(
        "GET /api/objects?q={} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n",
        "x".repeat(8000)
    );
    assert_eq!(raw(a, &long).0, 400);

    // A client that disconnects mid-answer (a 1.4 MB asset, 1 KB read).
    for _ in 0..5 {
        let mut s = TcpStream::connect(a).unwrap();
        s.write_all(b"GET /assets/three.core.js HTTP/1.1\r\nHost: x\r\n\r\n").unwrap();
        let mut buf = [0u8; 1024];
        let _ = s.read(&mut buf);
        drop(s);
    }
    assert_eq!(get(a, "/api/stats").0, 200, "the viewer answers after clients went away");

    // 32 clients x 200 requests over keep-alive connections: all answered, threads and memory
    // come back, p99 reported.
    let threads = || std::fs::read_dir(format!("/proc/{}/task", server.pid())).unwrap().count();
    let rss_kb = || {
        let s = std::fs::read_to_string(format!("/proc/{}/status", server.pid())).unwrap();
        s.lines()
            .find(|l| l.starts_with("VmRSS:"))
            .unwrap()
            .split_whitespace()
            .nth(1)
            .unwrap()
            .parse::<u64>()
            .unwrap()
    };
    let idle_threads = threads();
    let targets: Vec<String> = [
        "/api/objects?limit=50",
        "/api/object?key=K",
        "/api/mesh?key=K",
        "/api/grasps?key=K",
        "/api/sdf?key=K&axis=1",
        "/api/stats",
    ]
    .iter()
    .map(|t| t.replace('K', &real))
    .collect();
    let started = Instant::now();
    let lat: Vec<Duration> = std::thread::scope(|sc| {
        let hs: Vec<_> = (0..32)
            .map(|c| {
                let targets = &targets;
                sc.spawn(move || {
                    let mut s = TcpStream::connect(a).unwrap();
                    s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
                    let mut r = BufReader::new(s.try_clone().unwrap());
                    let mut out = Vec::new();
                    for i in 0..200 {
                        let t = &targets[(c + i) % targets.len()];
                        let t0 = Instant::now();
                        s.write_all(format!("GET {t} HTTP/1.1\r\nHost: x\r\n\r\n").as_bytes())
                            .unwrap();
                        let (mut status, mut len) = (0u16, 0usize);
                        loop {
                            let mut line = String::new();
                            r.read_line(&mut line).unwrap();
                            let l = line.trim_end();
                            if l.is_empty() {
                                break;
                            }
                            if l.starts_with("HTTP/1.1") {
                                status = l.split_whitespace().nth(1).unwrap().parse().unwrap();
                            } else if let Some(v) =
                                l.to_ascii_lowercase().strip_prefix("content-length:")
                            {
                                len = v.trim().parse().unwrap();
                            }
                        }
                        let mut body = vec![0; len];
                        r.read_exact(&mut body).unwrap();
                        assert_eq!(status, 200, "{t}: {}", String::from_utf8_lossy(&body));
                        out.push(t0.elapsed());
                    }
                    out
                })
            })
            .collect();
        hs.into_iter().flat_map(|h| h.join().unwrap()).collect()
    });
    let wall = started.elapsed();
    let mut sorted = lat.clone();
    sorted.sort();
    let p = |q: f64| sorted[((sorted.len() - 1) as f64 * q) as usize].as_secs_f64() * 1e3;
    eprintln!(
        "serve: {} requests from 32 clients in {:.1} s: median {:.1} ms, p99 {:.1} ms; RSS {} MB",
        lat.len(),
        wall.as_secs_f64(),
        p(0.5),
        p(0.99),
        rss_kb() / 1024
    );
    assert_eq!(lat.len(), 32 * 200);
    assert!(rss_kb() < 512 * 1024, "the viewer's memory grew to {} MB", rss_kb() / 1024);
    // tiny_http's connection threads above its minimum of 4 end 5 s after their client left.
    let deadline = Instant::now() + Duration::from_secs(20);
    while threads() > idle_threads + 4 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(200));
    }
    assert!(
        threads() <= idle_threads + 4,
        "threads: {} idle, {} after the clients left",
        idle_threads,
        threads()
    );
    drop(server);
    assert_eq!(digest(db), before, "the viewer changed the database");
}

#[test]
fn a_build_runs_while_the_viewer_is_open_and_the_next_answer_shows_it() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("live.redb");
    assert!(run_dexnet(&db, &["init"]).status.success());
    let cube = fixtures().join("formats/cube.obj");
    assert!(run_dexnet(&db, &["import", cube.to_str().unwrap()]).status.success());
    let server = Server::start(&db, &[]);
    let a = server.addr();
    assert_eq!(get_json(a, "/api/objects")["total"], 1);
    let grasps_before = get_json(a, "/api/stats")["grasps"].clone();
    assert_eq!(grasps_before, 0);
    // Writers open the file while the viewer is idle: an import and a build succeed.
    let sphere = fixtures().join("meshes/sphere_r04.off");
    let o = run_dexnet(&db, &["import", sphere.to_str().unwrap()]);
    assert!(o.status.success(), "import while serving: {}", stderr(&o));
    let mut args = vec!["build", "--stages", "sdf,grasps,quality"];
    args.extend(SMALL);
    let o = run_dexnet(&db, &args);
    assert!(o.status.success(), "build while serving: {}", stderr(&o));
    let page = get_json(a, "/api/objects");
    assert_eq!(page["total"], 2, "the next answer sees the new object");
    assert!(page["objects"].as_array().unwrap().iter().all(|o| o["grasps"].as_u64().unwrap() > 0));
    assert!(get_json(a, "/api/stats")["grasps"].as_u64().unwrap() > 0);
}

#[test]
fn payloads_hold_the_stored_arrays_and_releases_are_served() {
    let db = built();
    let server = Server::start(db, &[]);
    let a = server.addr();
    let key =
        json(&run_dexnet(db, &["ls", "--json"]))["objects"][0]["key"].as_str().unwrap().to_string();
    let q = key.replace('/', "%2F");
    let (status, body) = get(a, &format!("/api/grasps?key={q}"));
    assert_eq!(status, 200);
    let (head, arrays) = dexnet::serve::payload::parse(&body).expect("a payload");
    let show = json(&run_dexnet(db, &["show", &key, "--json", "--top", "1000"]));
    let n = show["num_grasps"].as_u64().unwrap() as usize;
    assert_eq!(head["n"], n);
    let f32s = |name: &str| -> Vec<f32> {
        let b = &arrays.iter().find(|(n, _)| n == name).unwrap().1;
        b.chunks(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect()
    };
    let (ids, pf, width) = (
        arrays
            .iter()
            .find(|(n, _)| n == "id")
            .unwrap()
            .1
            .chunks(4)
            .map(|c| u32::from_le_bytes(c.try_into().unwrap()))
            .collect::<Vec<_>>(),
        f32s("pf"),
        f32s("width"),
    );
    for g in show["grasps"].as_array().unwrap() {
        let i = ids.iter().position(|&x| u64::from(x) == g["id"].as_u64().unwrap()).unwrap();
        assert!((f64::from(pf[i]) - g["pf"].as_f64().unwrap()).abs() < 1e-6);
        assert!((f64::from(width[i]) - g["width"].as_f64().unwrap()).abs() < 1e-6);
    }
    let (_, mesh) = get(a, &format!("/api/mesh?key={q}"));
    let (mh, _) = dexnet::serve::payload::parse(&mesh).unwrap();
    let faces =
        &mh["arrays"].as_array().unwrap().iter().find(|x| x["name"] == "faces").unwrap()["shape"];
    assert_eq!(faces[0], show["faces"]);
    // A release is served read-only from its frozen blobs.
    let copy = tempfile::tempdir().unwrap();
    let db2 = copy.path().join("r.redb");
    std::fs::copy(db, &db2).unwrap();
    assert!(run_dexnet(&db2, &["release", "create", "v1"]).status.success());
    drop(server);
    let server = Server::start(&db2, &["--release", "v1"]);
    let page = get_json(server.addr(), "/api/objects");
    assert_eq!(
        page["total"].as_u64().unwrap() as usize,
        json(&run_dexnet(db, &["ls", "--json"]))["objects"].as_array().unwrap().len()
    );
    let (status, body) = get(server.addr(), &format!("/api/similar?key={q}"));
    assert_eq!(status, 404, "{}", String::from_utf8_lossy(&body));
    let o = Command::new(env!("CARGO_BIN_EXE_dexnet"))
        .arg("--db")
        .arg(&db2)
        .args(["serve", "--release", "nope", "--port", "0"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(stderr(&o).contains("nope"), "{}", stderr(&o));
}

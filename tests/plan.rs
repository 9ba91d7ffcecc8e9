//! `dexnet plan`, `dexnet experiment` and `dexnet render` on the fixture meshes: ranked grasps
//! by lower confidence bound, a database left unchanged, files that real readers open, and
//! results that do not depend on the thread count.

use std::path::{Path, PathBuf};

use crate::common::*;

const FAST: &[&str] = &["--grasps", "30", "--samples", "40", "--sdf-dim", "48"];

fn built(dir: &Path) -> PathBuf {
    let db = dir.join("d.redb");
    assert!(run_dexnet(&db, &["init"]).status.success());
    let o = run_dexnet(&db, &["import", fixtures().join("meshes").to_str().unwrap(), "--json"]);
    assert_eq!(json(&o)["failed"], serde_json::json!([]), "{}", stdout(&o));
    let mut args = vec!["build", "--json"];
    args.extend_from_slice(FAST);
    let o = run_dexnet(&db, &args);
    assert!(o.status.success(), "{}{}", stdout(&o), stderr(&o));
    db
}

fn digest(db: &Path) -> String {
    json(&run_dexnet(db, &["check", "--digest", "--json"]))["digest"].as_str().unwrap().to_string()
}

fn png_size(path: &Path) -> (u32, u32) {
    let d = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let r = d.read_info().unwrap();
    (r.info().width, r.info().height)
}

#[test]
fn plans_rank_by_lower_confidence_bound_and_change_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let db = built(dir.path());
    let before = digest(&db);
    for policy in ["dexnet", "thompson", "uniform"] {
        let o = run_dexnet(
            &db,
            &[
                "plan",
                "meshes/box_04x06x10",
                "--policy",
                policy,
                "--iterations",
                "300",
                "--top",
                "30",
                "--json",
            ],
        );
        assert!(o.status.success(), "{}", stderr(&o));
        let doc = json(&o);
        assert_eq!(
            (doc["object"].as_str(), doc["policy"].as_str(), doc["iterations"].as_u64()),
            (Some("meshes/box_04x06x10"), Some(policy), Some(300))
        );
        let grasps = doc["grasps"].as_array().unwrap();
        assert_eq!(grasps.len(), 30, "{doc}");
        let lcb: Vec<f64> = grasps.iter().map(|g| g["lcb"].as_f64().unwrap()).collect();
        assert!(lcb.windows(2).all(|w| w[0] >= w[1]), "{policy}: not best first: {lcb:?}");
        for g in grasps {
            let (l, m) = (g["lcb"].as_f64().unwrap(), g["mean"].as_f64().unwrap());
            assert!(0.0 <= l && l <= m && m <= 1.0, "{g}");
            for k in ["id", "center", "axis", "width"] {
                assert!(!g[k].is_null(), "{k} missing: {g}");
            }
        }
        if policy == "dexnet" {
            assert_eq!(doc["neighbors"].as_array().unwrap().len(), 10, "{doc}");
            assert!(
                doc["neighbors"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .all(|n| n["key"] != "meshes/box_04x06x10")
            );
        }
    }
    // The planner's best arm is a good grasp: its stored P_F is well above the median.
    let doc =
        json(&run_dexnet(&db, &["plan", "meshes/box_04x06x10", "--iterations", "2000", "--json"]));
    let best = doc["grasps"][0]["stored_pf"].as_f64().unwrap();
    let show = json(&run_dexnet(&db, &["show", "meshes/box_04x06x10", "--json", "--top", "30"]));
    let mut pfs: Vec<f64> =
        show["grasps"].as_array().unwrap().iter().map(|g| g["pf"].as_f64().unwrap()).collect();
    pfs.sort_by(f64::total_cmp);
    assert!(best >= pfs[pfs.len() / 2], "best arm P_F {best} is below the median {:?}", pfs);
    // A file from outside, planned without priors: candidates sampled in memory.
    let mug = fixtures().join("meshes/mug_r04_h10.obj");
    let o = run_dexnet(
        &db,
        &[
            "plan",
            "--mesh",
            mug.to_str().unwrap(),
            "--policy",
            "thompson",
            "--iterations",
            "100",
            "--grasps",
            "20",
            "--json",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(json(&o)["candidates"], 20);
    let o = run_dexnet(
        &db,
        &[
            "plan",
            "--mesh",
            mug.to_str().unwrap(),
            "--iterations",
            "100",
            "--grasps",
            "20",
            "--json",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        json(&o)["neighbors"][0]["key"],
        "meshes/mug_r04_h10",
        "the stored mug is the file's nearest object"
    );
    assert_eq!(digest(&db), before, "plan changed the database");
    // Bad input: one sentence, exit 1.
    let o = run_dexnet(&db, &["plan", "meshes/box_04x06x10", "--policy", "ucb"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("unknown policy \"ucb\"; use uniform, thompson or dexnet"),
        "{}",
        stderr(&o)
    );
    let o = run_dexnet(&db, &["plan", "no/such"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("no object \"no/such\""), "{}", stderr(&o));

    // A picture of the object with its best grasps.
    let png = dir.path().join("box.png");
    let o = run_dexnet(
        &db,
        &[
            "render",
            "meshes/box_04x06x10",
            "--out",
            png.to_str().unwrap(),
            "--grasps",
            "5",
            "--json",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(json(&o)["grasps"].as_array().unwrap().len(), 5);
    assert_eq!(png_size(&png), (800, 600));
    let o = run_dexnet(&db, &["render", "meshes/box_04x06x10", "--out", png.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("already exists; pass --force"), "{}", stderr(&o));
}

#[test]
fn experiment_writes_its_tables_and_plots_the_same_for_any_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let db = built(dir.path());
    let run = |out: &Path, jobs: &str| {
        let o = run_dexnet(
            &db,
            &[
                "experiment",
                "--test",
                "3",
                "--validation",
                "3",
                "--trials",
                "3",
                "--iterations",
                "60",
                "--neighbors",
                "4",
                "--jobs",
                jobs,
                "--out",
                out.to_str().unwrap(),
                "--json",
            ],
        );
        assert!(o.status.success(), "{}", stderr(&o));
        json(&o)
    };
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let doc = run(&a, "1");
    run(&b, "2");
    let csv_a = std::fs::read_to_string(a.join("convergence.csv")).unwrap();
    assert_eq!(
        csv_a,
        std::fs::read_to_string(b.join("convergence.csv")).unwrap(),
        "results depend on --jobs"
    );
    let lines: Vec<&str> = csv_a.lines().collect();
    assert_eq!(lines[0], "iteration,policy,mean_normalized_pf,std_error");
    assert_eq!(lines.len(), 1 + 3 * 60);
    for l in &lines[1..] {
        let f: Vec<&str> = l.split(',').collect();
        let (m, se): (f64, f64) = (f[2].parse().unwrap(), f[3].parse().unwrap());
        assert!((0.0..=1.0).contains(&m) && se >= 0.0, "{l}");
    }
    assert_eq!(doc["test_objects"], 3, "{doc}");
    assert_eq!(doc["bandwidths"]["fitted"], true, "{doc}");
    // The fitted bandwidths were stored and are now the plan's default.
    let plan =
        json(&run_dexnet(&db, &["plan", "meshes/box_04x06x10", "--iterations", "10", "--json"]));
    assert_eq!(
        plan["bandwidths"],
        serde_json::json!({
        "grasp": doc["bandwidths"]["grasp"], "gradient": doc["bandwidths"]["gradient"], "shape": doc["bandwidths"]["shape"]})
    );
    assert_eq!(png_size(&a.join("convergence.png")), (800, 500));
    let (w, h) = png_size(&a.join("objects.png"));
    assert!(w >= 3 * 320 && h >= 220, "objects.png: {w}x{h}");
    for f in ["convergence.svg", "objects.svg"] {
        let text = std::fs::read_to_string(a.join(f)).unwrap();
        let xml =
            roxmltree::Document::parse(&text).unwrap_or_else(|e| panic!("{f} is not XML: {e}"));
        let names: Vec<&str> = xml.descendants().filter_map(|n| n.text()).collect();
        for p in ["uniform", "thompson", "dexnet"] {
            assert!(names.contains(&p), "{f} has no legend entry {p}");
        }
    }
    let objects = std::fs::read_to_string(a.join("objects.csv")).unwrap();
    assert_eq!(objects.lines().count(), 1 + 3 * 3, "{objects}");
    let shown = doc["objects"][0]["key"].as_str().unwrap().to_string();
    let c = dir.path().join("c");
    let o = run_dexnet(
        &db,
        &[
            "experiment",
            "--test",
            "3",
            "--validation",
            "3",
            "--trials",
            "1",
            "--iterations",
            "10",
            "--bandwidths",
            "0.1,10,1",
            "--show",
            &shown,
            "--out",
            c.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let safe: String = shown
        .chars()
        .map(|ch| if ch.is_ascii_alphanumeric() || ch == '-' || ch == '_' { ch } else { '_' })
        .collect();
    assert!(
        c.join(format!("object-{safe}.png")).exists()
            && c.join(format!("object-{safe}.svg")).exists()
    );
}

#[test]
fn experiment_runs_prior_sets_and_sensitivity_and_stores_the_tuned_update_scale() {
    let dir = tempfile::tempdir().unwrap();
    let db = built(dir.path());
    let base = ["--test", "3", "--validation", "3", "--trials", "2", "--neighbors", "4", "--json"];
    let run = |extra: &[&str], out: &Path| {
        let mut args = vec!["experiment", "--out", out.to_str().unwrap()];
        args.extend_from_slice(&base);
        args.extend_from_slice(extra);
        let o = run_dexnet(&db, &args);
        assert!(o.status.success(), "{}", stderr(&o));
        json(&o)
    };
    // Tuned: every scale scored on the validation objects, the chosen one stored for `plan`.
    let a = dir.path().join("a");
    let doc = run(&["--iterations", "40", "--priors", "2,1000", "--bandwidth-scale", "0.1,1"], &a);
    let tuning = &doc["update_tuning"];
    let tried: Vec<serde_json::Value> = tuning["scores"]
        .as_array()
        .unwrap()
        .iter()
        .map(
            |s| serde_json::json!({"update_scale": s["update_scale"], "prior_cap": s["prior_cap"]}),
        )
        .collect();
    // The paper's model first, then every scale with every cap.
    assert_eq!(tried.len(), 12, "{doc}");
    assert_eq!(tried[0], serde_json::json!({"update_scale": 1.0, "prior_cap": null}));
    assert!(tried.contains(&tuning["chosen"]), "{doc}");
    assert_eq!(doc["update_scale"], tuning["chosen"]["update_scale"]);
    assert_eq!(doc["prior_cap"], tuning["chosen"]["prior_cap"]);
    let names: Vec<&str> =
        doc["policies"].as_array().unwrap().iter().map(|p| p["policy"].as_str().unwrap()).collect();
    // 1000 exceeds the prior objects: that curve is `dexnet` itself; a factor of 1 is too.
    assert_eq!(
        names,
        ["uniform", "thompson", "dexnet", "dexnet-bandwidth-x0.1", "dexnet-2-priors"],
        "{doc}"
    );
    let prior = doc["split"]["prior"].as_u64().unwrap();
    assert_eq!(
        doc["prior_sets"],
        serde_json::json!([{"asked": 2, "used": 2}, {"asked": 1000, "used": prior}])
    );
    let key = doc["objects"][0]["key"].as_str().unwrap();
    let plan = json(&run_dexnet(&db, &["plan", key, "--iterations", "10", "--json"]));
    assert_eq!(plan["update_scale"], doc["update_scale"], "{plan}");
    assert_eq!(plan["prior_cap"], doc["prior_cap"], "{plan}");
    // The report and the Fig. 7 pictures of the largest and smallest gains.
    let md = std::fs::read_to_string(a.join("report.md")).unwrap();
    for s in ["## Fig. 5", "## Never worse than no priors", "## Figs. 6 and 1", "## Fig. 8"] {
        assert!(md.contains(s), "report.md lacks {s}:\n{md}");
    }
    let pictures = doc["pictures"].as_array().unwrap();
    assert!(pictures.len() >= 3, "{doc}");
    for p in pictures {
        let f = a.join(p["file"].as_str().unwrap());
        assert_eq!(png_size(&f), (360, 300));
        assert!(md.contains(p["file"].as_str().unwrap()));
    }
    assert_eq!(doc["largest_gain"][0]["key"], {
        let mut best = (f64::NEG_INFINITY, String::new());
        for o in doc["objects"].as_array().unwrap() {
            let g = o["gain_over_ts"].as_f64().unwrap();
            if g > best.0 {
                best = (g, o["key"].as_str().unwrap().to_string());
            }
        }
        serde_json::json!(best.1)
    });
    // A given scale is used as given; an out-of-range one is refused.
    let b = run(
        &["--iterations", "20", "--update-scale", "0.25", "--prior-cap", "4"],
        &dir.path().join("b"),
    );
    assert_eq!(
        (&b["update_scale"], &b["prior_cap"]),
        (&serde_json::json!(0.25), &serde_json::json!(4.0))
    );
    assert!(b["update_tuning"].is_null());
    let plan = json(&run_dexnet(&db, &["plan", key, "--iterations", "10", "--json"]));
    assert_eq!(
        (&plan["update_scale"], &plan["prior_cap"]),
        (&serde_json::json!(0.25), &serde_json::json!(4.0))
    );
    let o = run_dexnet(&db, &["experiment", "--update-scale", "2", "--out", "x"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("--update-scale 2"), "{}", stderr(&o));

    // Fig. 8's uncertainty: candidates relabelled in memory (the file is untouched); more noise,
    // lower P_F for the best candidates.
    let before = digest(&db);
    let fixed = ["--iterations", "20", "--bandwidths", "0.1,10,1", "--update-scale", "1"];
    let mut best = Vec::new();
    for u in ["low", "high"] {
        let mut extra = fixed.to_vec();
        extra.extend_from_slice(&["--uncertainty", u]);
        let d = run(&extra, &dir.path().join(u));
        assert_eq!(d["uncertainty"]["relabelled"], true, "{d}");
        let b: f64 =
            d["objects"].as_array().unwrap().iter().map(|o| o["best_pf"].as_f64().unwrap()).sum();
        best.push(b);
    }
    assert!(
        best[1] < best[0],
        "best P_F at high uncertainty {} not below low {}",
        best[1],
        best[0]
    );
    assert_eq!(digest(&db), before, "relabelling changed the database");
    for bad in [
        vec!["--uncertainty", "medium"],
        vec!["--uncertainty", "0.01,0.2,x"],
        vec!["--prior-cap", "4"],
    ] {
        let mut args = vec!["experiment", "--out", "x"];
        args.extend_from_slice(&bad);
        let o = run_dexnet(&db, &args);
        assert_eq!(o.status.code(), Some(1), "{bad:?}");
        assert!(stderr(&o).contains(&format!("{} {}", bad[0], bad[1])), "{}", stderr(&o));
    }
}

//! Time per bandit iteration at K = 250, including the quality sample (one perturbed
//! force-closure evaluation with contact search, as the quality stage draws them), for each
//! policy, on real objects. The issue's target is under 50 microseconds (the paper: 16 ms UA,
//! 17 ms TS, 22 ms Dex-Net). The Dex-Net policy's priors come from the other objects of the run
//! (their grasps labelled with 100 samples each here, to keep the setup short), with the default
//! bandwidths; the sample cost and the kernel work per iteration do not depend on them.
//!
//! ```sh
//! cargo bench --bench plan [-- MESH ...]     # default: the first 6 YCB meshes in ../shared/meshes/ycb
//! ```

use std::sync::Arc;
use std::time::Instant;

use dexnet::grasp::antipodal;
use dexnet::mesh::{import, preprocess};
use dexnet::pipeline::options::{BuildOptions, object_rng};
use dexnet::pipeline::plan::{self, ClosureReward};
use dexnet::pipeline::stages::{features, grasps, quality};
use dexnet::planner::ArmModel;
use dexnet::planner::Policy;
use dexnet::planner::kernel::{Bandwidths, ObjectFeatures, PriorObject};
use dexnet::sdf;

const ITERATIONS: usize = 2000;
const RUNS: usize = 5;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let mut meshes: Vec<std::path::PathBuf> =
        std::env::args().skip(1).filter(|a| !a.starts_with('-')).map(Into::into).collect();
    if meshes.is_empty() {
        let ycb = root.join("../shared/meshes/ycb");
        let mut names: Vec<_> =
            std::fs::read_dir(&ycb).unwrap().filter_map(|e| e.ok()).map(|e| e.path()).collect();
        names.sort();
        meshes = names
            .into_iter()
            .map(|p| p.join("google_16k/textured.obj"))
            .filter(|p| p.exists())
            .take(6)
            .collect();
    }
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let mut opts = BuildOptions::default();
    opts.quality.samples = 100;
    // Every object: grid, 250 candidates, features, labels.
    struct Obj {
        name: String,
        grid: sdf::SdfGrid,
        set: dexnet::records::v1::GraspSetRecord,
        features: ObjectFeatures,
        torque: f64,
    }
    let objs: Vec<Obj> = meshes
        .iter()
        .map(|path| {
            let bytes = std::fs::read(path).unwrap();
            let mesh = import::parse(&bytes, import::Format::from_path(path).unwrap()).unwrap();
            let can = preprocess::canonicalize(&mesh, true).unwrap();
            let grid = sdf::compute(&can.mesh, &opts.sdf).unwrap();
            let view = grid.view();
            let mut rng = object_rng(0, &[0; 32], "grasps", 0);
            let sampled =
                antipodal::sample(&can.mesh, &view, &opts.gripper, &opts.sampler, &mut rng);
            let mut set = grasps::grasp_set_record(&sampled, grasps::params(&opts), [0; 32]);
            set.quality = Some(quality::label_grasps(
                &view,
                &set,
                quality::torque_scale(&can.mesh),
                &quality::params(&opts),
            ));
            let f = features::feature_set(&view, &set.grasps, [0; 32], &opts.features);
            // No CNN here: the shape term compares a constant, so it does not weigh in.
            let features = ObjectFeatures {
                embedding: vec![0.0; 100],
                grasps: plan::grasp_features(
                    &set.grasps,
                    Some((f.values.as_slice(), f.len as usize)),
                ),
            };
            let name = path.strip_prefix(&root).unwrap_or(path).display().to_string();
            Obj { name, grid, set, features, torque: quality::torque_scale(&can.mesh) }
        })
        .collect();
    println!(
        "{:<44} {:>5} {:>12} {:>12} {:>12}",
        "object (1 thread, 2000 iterations)", "K", "uniform us", "thompson us", "dexnet us"
    );
    let mut all: Vec<Vec<f64>> = vec![Vec::new(); 3];
    for (i, o) in objs.iter().enumerate() {
        let priors: Vec<PriorObject> = objs
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != i)
            .map(|(_, p)| {
                let pf = p.set.quality.as_ref().unwrap().labels.iter().map(|l| l.pf).collect();
                PriorObject { features: p.features.clone(), pf }
            })
            .collect();
        let bw = Bandwidths::default();
        let correlated = Arc::new(ArmModel::from_features(&o.features, &priors, &bw).unwrap());
        let independent = Arc::new(ArmModel::independent(o.set.grasps.len()).unwrap());
        let params =
            plan::robust_params(o.set.quality.as_ref().map(|q| &q.params), o.torque, opts.gripper);
        let view = o.grid.view();
        let mut row = Vec::new();
        for (pi, policy) in Policy::ALL.into_iter().enumerate() {
            let model =
                if policy == Policy::Dexnet { correlated.clone() } else { independent.clone() };
            let times: Vec<f64> = (0..RUNS)
                .map(|run| {
                    pool.install(|| {
                        let (choices, samples) =
                            plan::run_rngs(run as u64, &[0; 32], policy.name());
                        let mut reward = ClosureReward::new(&view, &o.set.grasps, params, samples);
                        let t0 = Instant::now();
                        // The experiment's loop: a step and the best arm after every iteration.
                        let r = plan::run_plan(
                            policy,
                            model.clone(),
                            choices,
                            &mut reward,
                            ITERATIONS,
                            |_, p| {
                                std::hint::black_box(p.best());
                            },
                        );
                        std::hint::black_box(r);
                        t0.elapsed().as_secs_f64() * 1e6 / ITERATIONS as f64
                    })
                })
                .collect();
            let m = median(times);
            all[pi].push(m);
            row.push(m);
        }
        let name: String =
            o.name.chars().rev().take(44).collect::<String>().chars().rev().collect();
        println!(
            "{:<44} {:>5} {:>12.2} {:>12.2} {:>12.2}",
            name,
            o.set.grasps.len(),
            row[0],
            row[1],
            row[2]
        );
    }
    println!(
        "median over objects: uniform {:.2} us, thompson {:.2} us, dexnet {:.2} us per iteration (target < 50 us; paper 16,000 / 17,000 / 22,000 us)",
        median(all[0].clone()),
        median(all[1].clone()),
        median(all[2].clone())
    );
}

//! The approach stage on one core: per mesh, the quality stage's P_F (the baseline the issue
//! compares with), then for each shipped gripper the approach search alone (36 angles, 2 mm
//! margin, 0.1 m standoff), the whole stage as `build` runs it (search and hand-aware P_F, given
//! the quality stage's labels) and its share of the quality stage's time (`stage%`, the issue's
//! target is at most 20%), the same without the labels (every reached sample closed again:
//! the counts must agree, and the bench stops if they do not); with the fraction of grasps that
//! have a free approach, the mean number of free angles, and mean P_F without and with the hand.
//!
//! ```sh
//! cargo bench --bench approach [-- MESH ...]   # default: the demo mug and the fixture box
//! ```

use std::time::Instant;

use dexnet::grasp::antipodal;
use dexnet::gripper::{HandModel, shipped_names};
use dexnet::mesh::{import, preprocess};
use dexnet::pipeline::options::{BuildOptions, object_rng};
use dexnet::pipeline::stages::{approaches, grasps, quality};
use dexnet::sdf;

fn main() {
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let mut meshes: Vec<std::path::PathBuf> =
        std::env::args().skip(1).filter(|a| !a.starts_with('-')).map(Into::into).collect();
    if meshes.is_empty() {
        meshes = ["fixtures/meshes/mug_r04_h10.obj", "fixtures/meshes/box_04x06x10.obj"]
            .iter()
            .map(|p| root.join(p))
            .collect();
    }
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    println!(
        "{:<28} {:<13} {:>7} {:>9} {:>9} {:>7} {:>9} {:>7} {:>7} {:>7} {:>7}",
        "mesh (1 thread)",
        "gripper",
        "P_F s",
        "search s",
        "stage s",
        "stage%",
        "unlab. s",
        "free%",
        "angles",
        "P_F",
        "hand"
    );
    for path in &meshes {
        let bytes = std::fs::read(path).unwrap();
        let mesh = import::parse(&bytes, import::Format::from_path(path).unwrap()).unwrap();
        let scanned = path.components().any(|c| c.as_os_str() == "ycb" || c.as_os_str() == "kit");
        let can = preprocess::canonicalize(&mesh, !scanned).unwrap();
        let opts = BuildOptions::default();
        pool.install(|| {
            let grid = sdf::compute(&can.mesh, &opts.sdf).unwrap();
            let view = grid.view();
            let mut rng = object_rng(0, &[0; 32], "grasps", 0);
            let sampled =
                antipodal::sample(&can.mesh, &view, &opts.gripper, &opts.sampler, &mut rng);
            let mut set = grasps::grasp_set_record(&sampled, grasps::params(&opts), [0; 32]);
            let scale = quality::torque_scale(&can.mesh);
            let t0 = Instant::now();
            let q = quality::label_grasps(&view, &set, scale, &quality::params(&opts));
            let t_pf = t0.elapsed().as_secs_f64();
            let unlabelled = set.clone();
            set.quality = Some(q.clone());
            let n = set.grasps.len().max(1) as f64;
            let mean_pf = q.labels.iter().map(|l| l.pf).sum::<f64>() / n;
            for name in shipped_names() {
                let hand = HandModel::shipped(name).unwrap();
                let o = BuildOptions { hand: hand.clone(), ..BuildOptions::default() };
                let want = approaches::params(&o);
                let only = dexnet::records::v2::ApproachParamsRecord { samples: 0, ..want.clone() };
                let t0 = Instant::now();
                let a = approaches::approach_set(&view, &hand, &set, &[0; 32], scale, &only);
                let t_search = t0.elapsed().as_secs_f64();
                let t0 = Instant::now();
                let h = approaches::approach_set(&view, &hand, &set, &[0; 32], scale, &want);
                let t_hand = t0.elapsed().as_secs_f64();
                let t0 = Instant::now();
                let slow = approaches::approach_set(&view, &hand, &unlabelled, &[0; 32], scale, &want);
                let t_slow = t0.elapsed().as_secs_f64();
                assert_eq!(slow, h, "the label shortcut changed a count");
                let free = a.approaches.iter().filter(|x| x.best.is_some()).count() as f64;
                let angles =
                    a.approaches.iter().map(|x| x.free.count_ones() as f64).sum::<f64>() / n;
                let hand_pf = if want.samples > 0 {
                    h.approaches
                        .iter()
                        .map(|x| x.hand_successes as f64 / x.hand_samples.max(1) as f64)
                        .sum::<f64>()
                        / n
                } else {
                    mean_pf
                };
                let file = path.file_name().unwrap().to_string_lossy();
                println!(
                    "{:<28} {:<13} {:>7.3} {:>9.3} {:>9.3} {:>6.1}% {:>9.3} {:>6.1}% {:>7.1} {:>7.3} {:>7.3}",
                    file.chars().take(28).collect::<String>(),
                    name,
                    t_pf,
                    t_search,
                    t_hand,
                    100.0 * t_hand / t_pf,
                    t_slow,
                    100.0 * free / n,
                    angles,
                    mean_pf,
                    hand_pf
                );
            }
        });
    }
}

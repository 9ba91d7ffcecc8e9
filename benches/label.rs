//! Full labelling of one object on one core: SDF, 250 antipodal grasps, and P_F from 500
//! perturbed samples each (125,000 closure evaluations with contact search), plus Ferrari-Canny.
//! The paper reports about 315 s per object per core; the target here is under 1 s.
//!
//! ```sh
//! cargo bench --bench label [-- MESH ...]     # default: every YCB mesh in ../shared/meshes/ycb
//! ```

use std::time::Instant;

use dexnet::grasp::antipodal;
use dexnet::mesh::{import, preprocess};
use dexnet::pipeline::options::{BuildOptions, object_rng};
use dexnet::pipeline::stages::{grasps, quality};
use dexnet::sdf;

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
            .collect();
    }
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let opts = BuildOptions::default();
    println!(
        "{:<48} {:>7} {:>8} {:>8} {:>9} {:>8} {:>8}",
        "mesh (1 thread)", "faces", "sdf s", "sample s", "P_F s", "total s", "grasps"
    );
    let mut totals = Vec::new();
    for path in &meshes {
        let bytes = std::fs::read(path).unwrap();
        let mesh = import::parse(&bytes, import::Format::from_path(path).unwrap()).unwrap();
        let can = preprocess::canonicalize(&mesh, true).unwrap();
        let (t_sdf, t_sample, t_pf, n) = pool.install(|| {
            let t0 = Instant::now();
            let grid = sdf::compute(&can.mesh, &opts.sdf).unwrap();
            let t1 = Instant::now();
            let view = grid.view();
            let mut rng = object_rng(0, &[0; 32], "grasps", 0);
            let sampled =
                antipodal::sample(&can.mesh, &view, &opts.gripper, &opts.sampler, &mut rng);
            let t2 = Instant::now();
            let set = grasps::grasp_set_record(&sampled, grasps::params(&opts), [0; 32]);
            let q = quality::label_grasps(
                &view,
                &set,
                quality::torque_scale(&can.mesh),
                &quality::params(&opts),
            );
            std::hint::black_box(&q);
            let t3 = Instant::now();
            (
                (t1 - t0).as_secs_f64(),
                (t2 - t1).as_secs_f64(),
                (t3 - t2).as_secs_f64(),
                set.grasps.len(),
            )
        });
        let total = t_sdf + t_sample + t_pf;
        totals.push(total);
        let name = path.strip_prefix(&root).unwrap_or(path).display().to_string();
        println!(
            "{:<48} {:>7} {:>8.3} {:>8.3} {:>9.3} {:>8.3} {:>8}",
            name.chars().rev().take(48).collect::<String>().chars().rev().collect::<String>(),
            can.mesh.faces.len(),
            t_sdf,
            t_sample,
            t_pf,
            total,
            n
        );
    }
    totals.sort_by(f64::total_cmp);
    if !totals.is_empty() {
        println!(
            "median total {:.3} s per object on one core (paper: ~315 s); {} samples x {} grasps per object",
            totals[totals.len() / 2],
            opts.quality.samples,
            opts.sampler.num_grasps
        );
    }
}

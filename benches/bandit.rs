//! Time per planner iteration at K = 250 for each policy: one `step` (Thompson draws over every
//! arm, one sample from a trivial Bernoulli reward source, the update) plus one `best()`, as the
//! experiment runs them (DESIGN 2.8: the best arm is recorded at every iteration).
//!
//! ```text
//! cargo bench --bench bandit            # 3 x 20 trials x 2000 iterations per policy
//! ```
//!
//! The Dex-Net model is built from synthetic features with the real sizes (8 grasp parameters,
//! 676 gradient values, 100-d embeddings; 10 prior objects x 250 grasps = 2500 prior grasps),
//! clustered so the kernel has a realistic mix of near and far pairs; its construction time is
//! printed too. Each iteration is timed on its own; the medians are over all iterations of all
//! trials, and the best of three repetitions is reported (shared machines are noisy). Lines starting with `RESULT` are for scripts.

use std::hint::black_box;
use std::sync::Arc;
use std::time::Instant;

use dexnet::planner::kernel::{candidate_kernel, prior_kernel};
use dexnet::planner::{
    ArmModel, Bandwidths, GraspFeatures, ObjectFeatures, Planner, Policy, PriorObject,
    RewardSource, sample_beta,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Beta, Distribution, StandardNormal};

const K: usize = 250;
const PRIOR_OBJECTS: usize = 10;
const ITERATIONS: usize = 2000;
const TRIALS: u64 = 20;

struct Bernoulli {
    p: Vec<f64>,
    rng: ChaCha8Rng,
}

impl RewardSource for Bernoulli {
    fn sample(&mut self, arm: usize) -> bool {
        self.rng.random::<f64>() < self.p[arm]
    }
}

fn normal(rng: &mut ChaCha8Rng) -> f32 {
    let x: f64 = StandardNormal.sample(rng);
    x as f32
}

/// Grasps around 25 surface prototypes, so some pairs are near and most are far.
fn object(rng: &mut ChaCha8Rng, protos: &[Vec<f32>], embedding: Vec<f32>) -> ObjectFeatures {
    let grasps = (0..K)
        .map(|_| {
            let proto = &protos[rng.random_range(0..protos.len())];
            let mut u = || rng.random::<f64>() * 2.0 - 1.0;
            let center = [0.04 * u(), 0.04 * u(), 0.04 * u()];
            let axis = [u(), u(), u()];
            let contacts =
                [[0.05 * u(), 0.05 * u(), 0.05 * u()], [0.05 * u(), 0.05 * u(), 0.05 * u()]];
            let gradients = proto.iter().map(|&g| g + 0.15 * normal(rng)).collect();
            GraspFeatures::from_geometry(center, axis, contacts, [0.0; 3], gradients)
        })
        .collect();
    ObjectFeatures { embedding, grasps }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let mut rng = ChaCha8Rng::seed_from_u64(2016);
    let protos: Vec<Vec<f32>> =
        (0..25).map(|_| (0..676).map(|_| 0.5 * normal(&mut rng)).collect()).collect();
    let emb = |rng: &mut ChaCha8Rng| -> Vec<f32> { (0..100).map(|_| 0.1 * normal(rng)).collect() };
    let e0 = emb(&mut rng);
    let cands = object(&mut rng, &protos, e0);
    let priors: Vec<PriorObject> = (0..PRIOR_OBJECTS)
        .map(|_| {
            let e = emb(&mut rng);
            let features = object(&mut rng, &protos, e);
            let pf = (0..K).map(|_| rng.random::<f64>()).collect();
            PriorObject { features, pf }
        })
        .collect();
    let bw = Bandwidths { grasp: 1.0, gradient: 8.0, shape: 1.0 };

    let t = Instant::now();
    let kk = candidate_kernel(&cands, &bw).unwrap();
    let t_kk = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let kp = prior_kernel(&cands, &priors, &bw).unwrap();
    let t_kp = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let model = Arc::new(ArmModel::from_features(&cands, &priors, &bw).unwrap());
    let t_model = t.elapsed().as_secs_f64();
    let mean_k = kk.values().iter().map(|&v| v as f64).sum::<f64>() / (K * K) as f64;
    let near = kk.values().iter().filter(|&&v| v > 0.1).count() as f64 / (K * K) as f64;
    println!(
        "kernel: K x K {:.1} ms, K x P (P = {}) {:.1} ms, ArmModel::from_features {:.1} ms; mean k {mean_k:.3}, {:.1}% of entries > 0.1",
        t_kk * 1e3,
        kp.cols(),
        t_kp * 1e3,
        t_model * 1e3,
        near * 100.0
    );
    println!(
        "RESULT kernel_kk_ms {:.3} kernel_kp_ms {:.3} model_ms {:.3}",
        t_kk * 1e3,
        t_kp * 1e3,
        t_model * 1e3
    );

    // Arm probabilities: the prior's P_F means plus noise, so the priors are informative.
    let truth: Vec<f64> = (0..K)
        .map(|l| {
            let (a, b) = model.prior(l).unwrap();
            (a / (a + b) + 0.1 * normal(&mut rng) as f64).clamp(0.0, 1.0)
        })
        .collect();

    // A stress case for `best()`: bandwidths 4x wider, so most pairs of arms are strongly
    // correlated and many arms have nearly the same posterior.
    let wide =
        Bandwidths { grasp: 4.0 * bw.grasp, gradient: 4.0 * bw.gradient, shape: 4.0 * bw.shape };
    let wide_model = Arc::new(ArmModel::from_features(&cands, &priors, &wide).unwrap());
    let kw = candidate_kernel(&cands, &wide).unwrap();
    let mean_w = kw.values().iter().map(|&v| v as f64).sum::<f64>() / (K * K) as f64;
    println!("wide kernel: mean k {mean_w:.3}");
    let runs = [
        (Policy::Uniform, "uniform", model.clone()),
        (Policy::Thompson, "thompson", model.clone()),
        (Policy::Dexnet, "dexnet", model.clone()),
        (Policy::Dexnet, "dexnet-wide", wide_model),
    ];

    // Best of 3 repetitions (the median of each), since the machines we share are noisy.
    for (policy, name, model) in runs {
        let mut reps: Vec<[f64; 5]> = Vec::new();
        let mut quality = 0.0;
        let top = truth.iter().copied().fold(0.0, f64::max);
        for _ in 0..3 {
            let (mut total, mut step, mut best) = (Vec::new(), Vec::new(), Vec::new());
            quality = 0.0;
            for trial in 0..TRIALS {
                let mut pl = Planner::new(policy, model.clone(), ChaCha8Rng::seed_from_u64(trial));
                let mut src =
                    Bernoulli { p: truth.clone(), rng: ChaCha8Rng::seed_from_u64(1000 + trial) };
                for _ in 0..ITERATIONS {
                    let t0 = Instant::now();
                    black_box(pl.step(&mut src));
                    let t1 = Instant::now();
                    black_box(pl.best());
                    let t2 = Instant::now();
                    step.push((t1 - t0).as_secs_f64() * 1e6);
                    best.push((t2 - t1).as_secs_f64() * 1e6);
                    total.push((t2 - t0).as_secs_f64() * 1e6);
                }
                quality += truth[pl.best().arm] / top;
            }
            let mean = total.iter().sum::<f64>() / total.len() as f64;
            let m = median(&mut total);
            let p90 = total[total.len() * 9 / 10];
            reps.push([m, median(&mut step), median(&mut best), mean, p90]);
        }
        let [m_total, m_step, m_best, mean, p90] =
            *reps.iter().min_by(|x, y| x[0].total_cmp(&y[0])).expect("3 repetitions");
        println!(
            "{name:>11}: median {m_total:6.2} us per iteration (step {m_step:6.2} + best {m_best:5.2}), mean {mean:6.2} us, p90 {p90:6.2} us; normalised P_F of best at T = {ITERATIONS}: {:.3}",
            quality / TRIALS as f64
        );
        println!(
            "RESULT {name} median_us {m_total:.3} step_us {m_step:.3} best_us {m_best:.3} mean_us {mean:.3} p90_us {p90:.3}"
        );
    }

    // The Beta sampler against rand_distr::Beta (constructed per draw, as the parameters change).
    let params: Vec<(f64, f64)> = (0..K).map(|l| model.prior(l).unwrap()).collect();
    let reps = 2000;
    let t = Instant::now();
    let mut acc = 0.0;
    for _ in 0..reps {
        for &(a, b) in &params {
            acc += sample_beta(&mut rng, a, b);
        }
    }
    let ours = t.elapsed().as_secs_f64() * 1e9 / (reps * K) as f64;
    let t = Instant::now();
    for _ in 0..reps {
        for &(a, b) in &params {
            acc += Beta::new(a, b).unwrap().sample(&mut rng);
        }
    }
    let theirs = t.elapsed().as_secs_f64() * 1e9 / (reps * K) as f64;
    black_box(acc);
    println!("beta draw: sample_beta {ours:.1} ns, rand_distr::Beta {theirs:.1} ns");
    println!("RESULT beta_ns ours {ours:.2} rand_distr {theirs:.2}");
}

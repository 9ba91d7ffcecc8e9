//! Throughput of `quality::force_closure` (the Monte Carlo inner loop of DESIGN 2.4) on the
//! scipy fixture's wrench sets and on realistic two-contact grasps, plus the wrench building
//! around it and Ferrari–Canny epsilon.
//!
//! ```text
//! cargo bench --bench force_closure        # fixture + Rust-generated grasps
//! cargo bench --bench force_closure -- --sets A.json   # also these sets (fixture format)
//! python3 tools/bench_closure.py          # the same sets through scipy too, and the ratio
//! ```
//!
//! Options after `--`: `--sets PATH` (repeatable), `--answers PATH` (write `collection index 0|1`
//! per set, for tools/bench_closure.py to compare with scipy), `--min-time SECONDS` (per timing,
//! default 1). Each timing repeats the whole collection until the time is reached and reports
//! the best of 3 such runs, since the machines we share are noisy. Lines starting with `RESULT`
//! are for scripts.
//!
//! Needs `[[bench]] name = "force_closure", harness = false` in Cargo.toml.

use std::hint::black_box;
use std::io::Write;
use std::time::Instant;

use dexnet::math::{Point3, Real, Vector3};
use dexnet::quality::{
    Contact, Wrench, WrenchParams, WrenchSet, ferrari_canny_l1, force_closure, grasp_force_closure,
};

struct Collection {
    name: String,
    sets: Vec<Vec<Wrench>>,
}

fn load(path: &str, name: &str) -> Collection {
    let header: serde_json::Value = serde_json::from_slice(
        &std::fs::read(path).unwrap_or_else(|e| panic!("reading {path}: {e}")),
    )
    .unwrap();
    let dir = std::path::Path::new(path).parent().unwrap();
    let bytes = std::fs::read(dir.join(header["binary"].as_str().unwrap())).unwrap();
    let all: Vec<Wrench> = bytes
        .chunks_exact(48)
        .map(|c| {
            std::array::from_fn(|k| Real::from_le_bytes(c[8 * k..8 * k + 8].try_into().unwrap()))
        })
        .collect();
    let sets = header["sets"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            let o = s["offset"].as_u64().unwrap() as usize;
            all[o..o + s["count"].as_u64().unwrap() as usize].to_vec()
        })
        .collect();
    Collection { name: name.to_owned(), sets }
}

/// xorshift64*, enough for benchmark inputs.
struct Rng(u64);

impl Rng {
    fn uniform(&mut self) -> Real {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as Real / (1u64 << 53) as Real
    }

    fn normal(&mut self) -> Real {
        let (u, v) = (1.0 - self.uniform(), self.uniform());
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }

    fn vector(&mut self) -> Vector3 {
        Vector3::new(self.normal(), self.normal(), self.normal())
    }
}

/// Monte Carlo-like samples: a nominal antipodal jaw grasp across a 6 cm object, with contact
/// points, normals (about 0.3 rad) and friction (0.5 +- 0.1) perturbed per sample.
fn realistic_grasps(n: usize) -> (Vec<(Contact, Contact, Real)>, WrenchParams) {
    let mut rng = Rng(0x5EED_2016);
    let params = WrenchParams::new(Point3::origin(), 0.05);
    let grasps = (0..n)
        .map(|_| {
            let axis = rng.vector().normalize();
            let p1 = Point3::from(axis * 0.03 + rng.vector() * 0.005);
            let p2 = Point3::from(-axis * 0.03 + rng.vector() * 0.005);
            let n1 = (-axis + rng.vector() * 0.3).normalize();
            let n2 = (axis + rng.vector() * 0.3).normalize();
            (Contact::new(p1, n1), Contact::new(p2, n2), (0.5 + 0.1 * rng.normal()).max(0.0))
        })
        .collect();
    (grasps, params)
}

/// Best-of-3 evaluations per second of `f` over `count` items, each run lasting `min_time`.
fn time(count: usize, min_time: f64, mut f: impl FnMut() -> usize) -> (f64, usize) {
    let mut best: f64 = 0.0;
    let mut last = 0;
    for _ in 0..3 {
        let start = Instant::now();
        let mut evals = 0;
        while start.elapsed().as_secs_f64() < min_time {
            last = f();
            evals += count;
        }
        best = best.max(evals as f64 / start.elapsed().as_secs_f64());
    }
    (best, last)
}

fn main() {
    let mut args = std::env::args().skip(1);
    let fixture = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/closure/wrench_sets.json");
    let mut collections = vec![load(fixture, "fixture")];
    let mut answers_path = None;
    let mut min_time = 1.0;
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--sets" => {
                let path = args.next().expect("--sets needs a path");
                let name =
                    std::path::Path::new(&path).file_stem().unwrap().to_string_lossy().into_owned();
                collections.push(load(&path, &name));
            }
            "--answers" => answers_path = Some(args.next().expect("--answers needs a path")),
            "--min-time" => {
                min_time =
                    args.next().and_then(|s| s.parse().ok()).expect("--min-time needs seconds")
            }
            _ => {} // cargo passes --bench
        }
    }
    let (grasps, params) = realistic_grasps(4000);
    let built: Vec<Vec<Wrench>> = grasps
        .iter()
        .map(|(a, b, mu)| WrenchSet::from_contacts(&[*a, *b], *mu, &params).unwrap().to_vec())
        .collect();
    collections.push(Collection { name: "rust_grasps".into(), sets: built });

    let mut answers =
        answers_path.as_ref().map(|p| std::io::BufWriter::new(std::fs::File::create(p).unwrap()));
    println!(
        "{:<14} {:>6} {:>9} {:>14} {:>10}",
        "collection", "sets", "closure", "evals/s", "us/eval"
    );
    for c in &collections {
        let (rate, inside) = time(c.sets.len(), min_time, || {
            c.sets.iter().filter(|s| force_closure(black_box(s.as_slice()))).count()
        });
        println!(
            "{:<14} {:>6} {:>9} {:>14.0} {:>10.3}",
            c.name,
            c.sets.len(),
            inside,
            rate,
            1e6 / rate
        );
        println!("RESULT force_closure {} {} {} {rate:.1}", c.name, c.sets.len(), inside);
        if let Some(out) = answers.as_mut() {
            for (i, s) in c.sets.iter().enumerate() {
                writeln!(out, "{} {i} {}", c.name, force_closure(s) as u8).unwrap();
            }
        }
    }
    let (rate, inside) = time(grasps.len(), min_time, || {
        grasps
            .iter()
            .filter(|(a, b, mu)| grasp_force_closure(black_box(a), b, *mu, &params).unwrap())
            .count()
    });
    println!(
        "{:<14} {:>6} {:>9} {:>14.0} {:>10.3}  (wrench building + closure)",
        "rust_grasps",
        grasps.len(),
        inside,
        rate,
        1e6 / rate
    );
    println!("RESULT grasp_force_closure rust_grasps {} {inside} {rate:.1}", grasps.len());
    let sample: Vec<&Vec<Wrench>> = collections.last().unwrap().sets.iter().take(200).collect();
    let (rate, _) = time(sample.len(), min_time, || {
        sample.iter().filter(|s| ferrari_canny_l1(s) > 0.0).count()
    });
    println!(
        "{:<14} {:>6} {:>9} {:>14.0} {:>10.3}  (ferrari_canny_l1, 20 wrenches)",
        "rust_grasps",
        sample.len(),
        "",
        rate,
        1e6 / rate
    );
    println!("RESULT ferrari_canny_l1 rust_grasps {} 0 {rate:.1}", sample.len());
}

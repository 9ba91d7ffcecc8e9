//! Retrieval quality of the shape embedding (issue 5, item 6): leave-one-out 1-NN category
//! accuracy over the labelled PSB models, for the CNN embedding and the D2 baseline in one run,
//! with the time each takes per object.
//!
//! ```text
//! cargo run --release --example eval_retrieval -- [--meshes DIR] [--model FILE.onnx] [--fold 0|1] [--threads N]
//! ```
//!
//! Every model of `DIR/psb/classification.cla` (default `../shared/meshes`) is parsed,
//! canonicalised as a synthetic mesh, rendered into its 50 views, passed through the CNN (the
//! shipped model unless `--model`) and max-pooled; its D2 descriptor is computed from the same
//! canonical mesh. For each evaluated set, a PCA to 100 dimensions is fitted on that set's pooled
//! features (as the database fits it on its own objects), and each object's nearest other object
//! by Euclidean distance votes its category. Sets:
//!
//! - `held-out`: the models the CNN never trained on, the odd ranks of `--fold` (default 0) of the
//!   per-class FNV-1a split that `tools/train_embedding.py` uses. This is the honest figure.
//! - `all`: every model, half of which the CNN trained on (for reference only).
//!
//! Times are per object with `--threads` rayon threads (default 1, the single-core figure).

use std::path::{Path, PathBuf};
use std::time::Instant;

use dexnet::embed::descriptor::{D2Params, d2};
use dexnet::embed::model::CnnModel;
use dexnet::embed::pca::Pca;
use dexnet::embed::render::{ViewParams, render_views};
use dexnet::embed::{EMBED_DIM, model::max_pool};
use dexnet::mesh::import::{Format, parse};
use dexnet::mesh::preprocess::canonicalize;

/// FNV-1a, 64 bit, as in `tools/train_embedding.py`.
fn fnv1a64(text: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// (model id, class) pairs of a PSB `.cla` file.
fn read_cla(path: &Path) -> Result<Vec<(String, String)>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut out = Vec::new();
    let mut lines = text.lines().skip(2);
    while let Some(line) = lines.next() {
        let parts: Vec<&str> = line.split_whitespace().collect();
        if parts.len() == 3 && !parts[0].chars().all(|c| c.is_ascii_digit()) {
            let n: usize = parts[2]
                .parse()
                .map_err(|_| format!("{}: bad count in {line:?}", path.display()))?;
            let mut taken = 0;
            while taken < n {
                let id = lines
                    .next()
                    .ok_or_else(|| format!("{}: class {} is short", path.display(), parts[0]))?
                    .trim();
                if !id.is_empty() {
                    out.push((id.to_string(), parts[0].to_string()));
                    taken += 1;
                }
            }
        }
    }
    Ok(out)
}

/// True for the models `fold` holds out of training (see the module docs).
fn held_out(models: &[(String, String)], fold: usize) -> Vec<bool> {
    let mut out = vec![false; models.len()];
    let mut classes: Vec<&str> = models.iter().map(|(_, c)| c.as_str()).collect();
    classes.sort();
    classes.dedup();
    for c in classes {
        let mut members: Vec<usize> = (0..models.len()).filter(|&i| models[i].1 == c).collect();
        members.sort_by_key(|&i| fnv1a64(&format!("psb/{}", models[i].0)));
        for (rank, &i) in members.iter().enumerate() {
            out[i] = rank % 2 != fold;
        }
    }
    out
}

/// Leave-one-out 1-NN accuracy of `vectors` (one per object) against `labels`.
fn loo_1nn(vectors: &[Vec<f32>], labels: &[&str]) -> f64 {
    let mut correct = 0;
    for i in 0..vectors.len() {
        let mut best = (f64::INFINITY, usize::MAX);
        for j in 0..vectors.len() {
            if i == j {
                continue;
            }
            let d: f64 =
                vectors[i].iter().zip(&vectors[j]).map(|(a, b)| ((a - b) as f64).powi(2)).sum();
            if d < best.0 {
                best = (d, j);
            }
        }
        correct += (labels[best.1] == labels[i]) as usize;
    }
    correct as f64 / vectors.len() as f64
}

struct Object {
    class: String,
    pooled: Vec<f32>,
    d2: Vec<f32>,
    secs_views: f64,
    secs_cnn: f64,
    secs_d2: f64,
}

fn run() -> Result<(), String> {
    let mut meshes = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/meshes");
    let mut model_path: Option<PathBuf> = None;
    let mut fold = 0usize;
    let mut threads = 1usize;
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut value = || it.next().ok_or_else(|| format!("{a} needs a value"));
        match a.as_str() {
            "--meshes" => meshes = PathBuf::from(value()?),
            "--model" => model_path = Some(PathBuf::from(value()?)),
            "--fold" => fold = value()?.parse().map_err(|e| format!("--fold: {e}"))?,
            "--threads" => threads = value()?.parse().map_err(|e| format!("--threads: {e}"))?,
            _ => return Err(format!("unknown argument {a}")),
        }
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()
        .map_err(|e| e.to_string())?;
    let mut model = match &model_path {
        Some(p) => CnnModel::load(p),
        None => CnnModel::shipped(),
    }
    .map_err(|e| e.to_string())?;
    let params = ViewParams { size: model.view_size(), ..ViewParams::default() };
    let models = read_cla(&meshes.join("psb/classification.cla"))?;
    let mask = held_out(&models, fold);

    let mut objects = Vec::with_capacity(models.len());
    let mut secs_pre = 0.0;
    for (id, class) in &models {
        let path = meshes.join(format!("psb/models/PSB_{id}.off"));
        let bytes = std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        let t = Instant::now();
        let mesh = parse(&bytes, Format::Off).map_err(|e| format!("{}: {e}", path.display()))?;
        let mesh = canonicalize(&mesh, false).map_err(|e| format!("{}: {e}", path.display()))?.mesh;
        secs_pre += t.elapsed().as_secs_f64();
        let t = Instant::now();
        let views = render_views(&mesh, &params);
        let secs_views = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let per_view = model.view_features(&views).map_err(|e| e.to_string())?;
        let pooled = max_pool(&per_view, model.feature_dim());
        let secs_cnn = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let d2 = d2(&mesh, &D2Params::default());
        let secs_d2 = t.elapsed().as_secs_f64();
        objects.push(Object { class: class.clone(), pooled, d2, secs_views, secs_cnn, secs_d2 });
    }

    println!(
        "model {} ({}), views {}x{}, {} PSB models in {} classes, fold {fold}, {threads} thread(s)",
        model.name(),
        model.id(),
        params.size,
        params.size,
        models.len(),
        {
            let mut c: Vec<&str> = models.iter().map(|m| m.1.as_str()).collect();
            c.sort();
            c.dedup();
            c.len()
        },
    );
    println!("leave-one-out 1-NN category accuracy (Euclidean):");
    println!("{:<10} {:>4} {:>16} {:>14} {:>10}", "set", "n", "cnn+pca(100)", "cnn pooled", "d2");
    for (name, select) in [("held-out", mask.clone()), ("all", vec![true; models.len()])] {
        let set: Vec<&Object> =
            objects.iter().zip(&select).filter(|(_, s)| **s).map(|(o, _)| o).collect();
        let labels: Vec<&str> = set.iter().map(|o| o.class.as_str()).collect();
        let dim = set[0].pooled.len();
        let rows: Vec<f32> = set.iter().flat_map(|o| o.pooled.iter().copied()).collect();
        let pca = Pca::fit(&rows, dim, EMBED_DIM).map_err(|e| e.to_string())?;
        let embedded: Vec<Vec<f32>> = set
            .iter()
            .map(|o| pca.project(&o.pooled))
            .collect::<Result<_, _>>()
            .map_err(|e| e.to_string())?;
        let pooled: Vec<Vec<f32>> = set.iter().map(|o| o.pooled.clone()).collect();
        let d2s: Vec<Vec<f32>> = set.iter().map(|o| o.d2.clone()).collect();
        println!(
            "{:<10} {:>4} {:>15.1}% {:>13.1}% {:>9.1}%   (pca rank {})",
            name,
            set.len(),
            100.0 * loo_1nn(&embedded, &labels),
            100.0 * loo_1nn(&pooled, &labels),
            100.0 * loo_1nn(&d2s, &labels),
            pca.rank()
        );
    }
    let n = objects.len() as f64;
    let mean = |f: fn(&Object) -> f64| objects.iter().map(f).sum::<f64>() / n;
    let max = |f: fn(&Object) -> f64| objects.iter().map(f).fold(0.0, f64::max);
    println!(
        "per object: views {:.1} ms + cnn {:.1} ms = {:.1} ms mean ({:.1} ms max); d2 {:.1} ms; parse+canonicalise {:.1} ms",
        1e3 * mean(|o| o.secs_views),
        1e3 * mean(|o| o.secs_cnn),
        1e3 * mean(|o| o.secs_views + o.secs_cnn),
        1e3 * max(|o| o.secs_views + o.secs_cnn),
        1e3 * mean(|o| o.secs_d2),
        1e3 * secs_pre / n
    );
    Ok(())
}

fn main() {
    if let Err(e) = run() {
        eprintln!("eval_retrieval: {e}");
        std::process::exit(1);
    }
}

//! Retrieval quality of the shape embedding (issue 5, item 6; issue 17, item 5): leave-one-out
//! 1-NN category accuracy, for the D2 baseline and one or more CNN models side by side in one
//! run, with the time each takes per object.
//!
//! ```text
//! cargo run --release --example eval_retrieval -- [--meshes DIR] [--model FILE.onnx]... [--fold 0|1] [--threads N]
//!     [--corpus DIR --fold-models F0.onnx,F1.onnx,F2.onnx]
//! ```
//!
//! Every model of `DIR/psb/classification.cla` (default `../shared/meshes`) is parsed,
//! canonicalised as a synthetic mesh, rendered into its 50 views (at each model's input size),
//! passed through each CNN (by default the shipped model and the earlier shipped ones; `--model`,
//! repeated, names others) and max-pooled; its D2 descriptor is computed from the same canonical mesh. For each evaluated
//! set, a PCA to 100 dimensions is fitted on that set's pooled features (as the database fits it
//! on its own objects), and each object's nearest other object by Euclidean distance votes its
//! category. Sets:
//!
//! - `held-out`: the models the CNN never trained on, the odd ranks of `--fold` (default 0) of the
//!   per-class FNV-1a split that `tools/train_embedding.py` uses. This is the honest figure.
//! - `all`: every model, half of which the CNN trained on (for reference only).
//!
//! With `--corpus DIR` (`../shared/corpus`), the corpus's PSB-derived models (sources `infomr`
//! and `labeled_psb`, categories lower-cased as the training script does) are evaluated instead,
//! leave-one-class-fold-out: each category's members are split into K folds (K = the number of
//! `--fold-models`; per category, members sorted by FNV-1a-64 of `corpus/<file>`, rank mod K),
//! and a query of fold F is answered by 1-NN against every other PSB-derived corpus model, all
//! embedded by `F`'s model (trained by `train_embedding.py --cv-fold F`, which never saw fold
//! F) with a PCA fitted on all of them. D2 and each `--model` answer the same queries by plain
//! leave-one-out (a `--model` that was trained on the corpus is a reference only).
//!
//! Times are per object with `--threads` rayon threads (default 1, the single-core figure), for
//! the first model.

use std::path::{Path, PathBuf};
use std::time::Instant;

use dexnet::embed::descriptor::{D2Params, d2};
use dexnet::embed::model::{CnnModel, EARLIER_MODELS};
use dexnet::embed::pca::Pca;
use dexnet::embed::render::{ViewParams, Views, render_views};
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
        correct += labels.get(nearest(vectors, i)).is_some_and(|l| *l == labels[i]) as usize;
    }
    correct as f64 / vectors.len() as f64
}

struct Object {
    class: String,
    /// Pooled features under each model, in `--model` order.
    pooled: Vec<Vec<f32>>,
    d2: Vec<f32>,
    secs_views: f64,
    /// CNN time of the first model.
    secs_cnn: f64,
    secs_d2: f64,
}

/// Parses, canonicalises, renders and embeds one mesh under every model.
fn embed_object(
    path: &Path,
    class: &str,
    models: &mut [CnnModel],
    params: &ViewParams,
    secs_pre: &mut f64,
) -> Result<Object, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let format =
        Format::from_path(path).ok_or_else(|| format!("{}: unknown format", path.display()))?;
    let t = Instant::now();
    let mesh = parse(&bytes, format).map_err(|e| format!("{}: {e}", path.display()))?;
    let mesh = canonicalize(&mesh, false).map_err(|e| format!("{}: {e}", path.display()))?.mesh;
    *secs_pre += t.elapsed().as_secs_f64();
    // Each model reads views of its own size: render once per size (the first model's is timed).
    let mut rendered: Vec<(usize, Views, f64)> = Vec::new();
    let mut pooled = Vec::with_capacity(models.len());
    let mut secs_cnn = 0.0;
    for (i, model) in models.iter_mut().enumerate() {
        let size = model.view_size();
        let at = match rendered.iter().position(|r| r.0 == size) {
            Some(at) => at,
            None => {
                let t = Instant::now();
                let views = render_views(&mesh, &ViewParams { size, ..*params });
                rendered.push((size, views, t.elapsed().as_secs_f64()));
                rendered.len() - 1
            }
        };
        let t = Instant::now();
        let per_view = model.view_features(&rendered[at].1).map_err(|e| e.to_string())?;
        pooled.push(max_pool(&per_view, model.feature_dim()));
        if i == 0 {
            secs_cnn = t.elapsed().as_secs_f64();
        }
    }
    let secs_views = rendered.first().map_or(0.0, |r| r.2);
    let t = Instant::now();
    let d2 = d2(&mesh, &D2Params::default());
    let secs_d2 = t.elapsed().as_secs_f64();
    Ok(Object { class: class.to_string(), pooled, d2, secs_views, secs_cnn, secs_d2 })
}

/// PCA(100) of `rows` fitted on themselves (as the database fits its own objects).
fn pca_embed(rows: &[&Vec<f32>]) -> Result<Vec<Vec<f32>>, String> {
    let dim = rows[0].len();
    let flat: Vec<f32> = rows.iter().flat_map(|r| r.iter().copied()).collect();
    let pca = Pca::fit(&flat, dim, EMBED_DIM).map_err(|e| e.to_string())?;
    rows.iter().map(|r| pca.project(r)).collect::<Result<_, _>>().map_err(|e| e.to_string())
}

/// The index of `vectors[i]`'s nearest other vector.
fn nearest(vectors: &[Vec<f32>], i: usize) -> usize {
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
    best.1
}

/// Median of `v`.
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}

fn print_times(objects: &[Object], secs_pre: f64, first: &CnnModel) {
    let n = objects.len() as f64;
    let mean = |f: fn(&Object) -> f64| objects.iter().map(f).sum::<f64>() / n;
    let max = |f: fn(&Object) -> f64| objects.iter().map(f).fold(0.0, f64::max);
    println!(
        "per object ({}): views {:.1} ms + cnn {:.1} ms = {:.1} ms mean, {:.1} ms median ({:.1} ms max); d2 {:.1} ms; parse+canonicalise {:.1} ms",
        first.name(),
        1e3 * mean(|o| o.secs_views),
        1e3 * mean(|o| o.secs_cnn),
        1e3 * mean(|o| o.secs_views + o.secs_cnn),
        1e3 * median(objects.iter().map(|o| o.secs_views + o.secs_cnn).collect()),
        1e3 * max(|o| o.secs_views + o.secs_cnn),
        1e3 * mean(|o| o.secs_d2),
        1e3 * secs_pre / n
    );
}

/// (path, key, class) of the corpus's PSB-derived meshes, in manifest order.
fn corpus_models(corpus: &Path) -> Result<Vec<(PathBuf, String, String)>, String> {
    let manifest = corpus.join("manifest.tsv");
    let text =
        std::fs::read_to_string(&manifest).map_err(|e| format!("{}: {e}", manifest.display()))?;
    let mut out = Vec::new();
    for line in text.lines().skip(1) {
        let cols: Vec<&str> = line.split('\t').collect();
        if cols.len() >= 3 && (cols[0] == "infomr" || cols[0] == "labeled_psb") {
            out.push((corpus.join(cols[2]), format!("corpus/{}", cols[2]), cols[1].to_lowercase()));
        }
    }
    Ok(out)
}

fn run() -> Result<(), String> {
    let mut meshes = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/meshes");
    let mut model_paths: Vec<PathBuf> = Vec::new();
    let mut fold = 0usize;
    let mut threads = 1usize;
    let mut corpus: Option<PathBuf> = None;
    let mut fold_models: Vec<PathBuf> = Vec::new();
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut value = || it.next().ok_or_else(|| format!("{a} needs a value"));
        match a.as_str() {
            "--meshes" => meshes = PathBuf::from(value()?),
            "--model" => model_paths.push(PathBuf::from(value()?)),
            "--fold" => fold = value()?.parse().map_err(|e| format!("--fold: {e}"))?,
            "--threads" => threads = value()?.parse().map_err(|e| format!("--threads: {e}"))?,
            "--corpus" => corpus = Some(PathBuf::from(value()?)),
            "--fold-models" => {
                fold_models = value()?.split(',').map(PathBuf::from).collect();
            }
            _ => return Err(format!("unknown argument {a}")),
        }
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()
        .map_err(|e| e.to_string())?;
    let mut models: Vec<CnnModel> = if model_paths.is_empty() {
        let mut v = vec![CnnModel::shipped().map_err(|e| e.to_string())?];
        for (name, bytes) in EARLIER_MODELS {
            v.push(CnnModel::from_bytes(bytes, name).map_err(|e| e.to_string())?);
        }
        v
    } else {
        model_paths
            .iter()
            .map(|p| CnnModel::load(p))
            .collect::<Result<_, _>>()
            .map_err(|e| e.to_string())?
    };
    let compared = models.len();
    for p in &fold_models {
        models.push(CnnModel::load(p).map_err(|e| e.to_string())?);
    }
    let params = ViewParams { size: models[0].view_size(), ..ViewParams::default() };
    let names: Vec<String> = models
        .iter()
        .map(|m| format!("{} ({}, views {}x{})", m.name(), m.id(), m.view_size(), m.view_size()))
        .collect();
    println!("models: {}; {threads} thread(s)", names.join(", "));

    if let Some(corpus) = corpus {
        if fold_models.len() < 2 {
            return Err("--corpus needs --fold-models with at least two models".into());
        }
        return run_corpus(&corpus, &mut models, compared, &params);
    }

    let cla = read_cla(&meshes.join("psb/classification.cla"))?;
    let mask = held_out(&cla, fold);
    let mut objects = Vec::with_capacity(cla.len());
    let mut secs_pre = 0.0;
    for (id, class) in &cla {
        let path = meshes.join(format!("psb/models/PSB_{id}.off"));
        objects.push(embed_object(&path, class, &mut models, &params, &mut secs_pre)?);
    }
    println!(
        "{} PSB models in {} classes, fold {fold}; leave-one-out 1-NN category accuracy (Euclidean; cnn: PCA(100) of the pooled features):",
        cla.len(),
        {
            let mut c: Vec<&str> = cla.iter().map(|m| m.1.as_str()).collect();
            c.sort();
            c.dedup();
            c.len()
        },
    );
    let mut header = format!("{:<10} {:>4} {:>8}", "set", "n", "d2");
    for m in &models {
        header.push_str(&format!(" {:>20}", m.name()));
    }
    println!("{header}");
    for (name, select) in [("held-out", mask.clone()), ("all", vec![true; cla.len()])] {
        let set: Vec<&Object> =
            objects.iter().zip(&select).filter(|(_, s)| **s).map(|(o, _)| o).collect();
        let labels: Vec<&str> = set.iter().map(|o| o.class.as_str()).collect();
        let d2s: Vec<Vec<f32>> = set.iter().map(|o| o.d2.clone()).collect();
        let mut row =
            format!("{:<10} {:>4} {:>7.1}%", name, set.len(), 100.0 * loo_1nn(&d2s, &labels));
        for m in 0..models.len() {
            let embedded = pca_embed(&set.iter().map(|o| &o.pooled[m]).collect::<Vec<_>>())?;
            row.push_str(&format!(" {:>19.1}%", 100.0 * loo_1nn(&embedded, &labels)));
        }
        println!("{row}");
    }
    print_times(&objects, secs_pre, &models[0]);
    Ok(())
}

/// The leave-one-class-fold-out evaluation on the corpus (see the module docs).
fn run_corpus(
    corpus: &Path,
    models: &mut [CnnModel],
    compared: usize,
    params: &ViewParams,
) -> Result<(), String> {
    let k = models.len() - compared;
    let items = corpus_models(corpus)?;
    // Folds exactly as train_embedding.py's class_folds.
    let mut fold_of = vec![0usize; items.len()];
    let mut classes: Vec<&str> = items.iter().map(|i| i.2.as_str()).collect();
    classes.sort();
    classes.dedup();
    for c in &classes {
        let mut members: Vec<usize> = (0..items.len()).filter(|&i| items[i].2 == *c).collect();
        members.sort_by_key(|&i| fnv1a64(&items[i].1));
        for (rank, &i) in members.iter().enumerate() {
            fold_of[i] = rank % k;
        }
    }
    let mut objects = Vec::with_capacity(items.len());
    let mut secs_pre = 0.0;
    for (path, _, class) in &items {
        objects.push(embed_object(path, class, models, params, &mut secs_pre)?);
    }
    let labels: Vec<&str> = objects.iter().map(|o| o.class.as_str()).collect();
    let n = objects.len();
    println!(
        "{n} PSB-derived corpus models (infomr, labeled_psb) in {} classes, {k} class folds; 1-NN category accuracy (Euclidean; cnn: PCA(100) fitted on all {n}):",
        classes.len()
    );
    let score = |vectors: &[Vec<f32>], queries: &[usize]| -> usize {
        queries.iter().filter(|&&i| labels[nearest(vectors, i)] == labels[i]).count()
    };
    let all: Vec<usize> = (0..n).collect();
    let d2s: Vec<Vec<f32>> = objects.iter().map(|o| o.d2.clone()).collect();
    println!("{:<44} {:>6.1}%", "d2 (leave-one-out)", 100.0 * score(&d2s, &all) as f64 / n as f64);
    for (m, model) in models.iter().enumerate().take(compared) {
        let embedded = pca_embed(&objects.iter().map(|o| &o.pooled[m]).collect::<Vec<_>>())?;
        println!(
            "{:<44} {:>6.1}%",
            format!("{} (leave-one-out)", model.name()),
            100.0 * score(&embedded, &all) as f64 / n as f64
        );
    }
    let mut correct = 0;
    let mut per_fold = Vec::new();
    for f in 0..k {
        let embedded =
            pca_embed(&objects.iter().map(|o| &o.pooled[compared + f]).collect::<Vec<_>>())?;
        let queries: Vec<usize> = (0..n).filter(|&i| fold_of[i] == f).collect();
        let c = score(&embedded, &queries);
        per_fold.push(format!(
            "fold {f}: {:.1}% of {}",
            100.0 * c as f64 / queries.len() as f64,
            queries.len()
        ));
        correct += c;
    }
    println!(
        "{:<44} {:>6.1}%   ({})",
        "fold models (each query by a model without it)",
        100.0 * correct as f64 / n as f64,
        per_fold.join(", ")
    );
    print_times(&objects, secs_pre, &models[0]);
    Ok(())
}

fn main() {
    if let Err(e) = run() {
        eprintln!("eval_retrieval: {e}");
        std::process::exit(1);
    }
}

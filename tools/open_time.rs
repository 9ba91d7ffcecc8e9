//! Times opening a database as every command does (`Store::open` read-only, then the `meta`
//! read that checks the schema version), RUNS times, and prints each time and the median in
//! milliseconds. Used by `tools/bench_limits.sh`.
//!
//!     cargo run --release --example open_time -- DB [RUNS]

use std::path::PathBuf;
use std::time::Instant;

use dexnet::store::{Access, Store};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = PathBuf::from(args.next().ok_or("usage: open_time DB [RUNS]")?);
    let runs: usize = args.next().map(|s| s.parse()).transpose()?.unwrap_or(7);
    let mut ms = Vec::with_capacity(runs);
    for _ in 0..runs {
        let t = Instant::now();
        let store = Store::open(&path, Access::Read)?;
        let objects = store.read()?.object_count()?;
        ms.push(t.elapsed().as_secs_f64() * 1e3);
        drop(store);
        if ms.len() == 1 {
            eprintln!("{}: {objects} objects", path.display());
        }
    }
    let mut sorted = ms.clone();
    sorted.sort_by(f64::total_cmp);
    let list: Vec<String> = ms.iter().map(|m| format!("{m:.2}")).collect();
    println!("open: median {:.2} ms over {runs} runs ({})", sorted[runs / 2], list.join(" "));
    Ok(())
}

//! `dexnet stats`: the dataset at a glance (objects per dataset and category, stages, grasps,
//! the P_F distribution, bytes per table, schema version and generation).

use std::fmt::Write as _;
use std::path::Path;

use crate::pipeline::stats::{self, Quartiles};
use crate::store::{Access, Store};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// How many categories to list (the largest first; all with --json).
    #[arg(long, default_value_t = 20)]
    categories: usize,
    /// Print one JSON document.
    #[arg(long)]
    json: bool,
    /// Table sizes as the file holds them (redb's pages, rounding included), reading every
    /// page; by default the per-object tables are the sum of their records' bytes.
    #[arg(long)]
    exact: bool,
}

fn quartiles(q: &Option<Quartiles>) -> String {
    match q {
        Some(q) => format!(
            "min {:.3}  q1 {:.3}  median {:.3}  q3 {:.3}  max {:.3}",
            q.min, q.q1, q.median, q.q3, q.max
        ),
        None => "-".into(),
    }
}

pub fn run(db: &Path, args: &Args) -> anyhow::Result<i32> {
    let store = Store::open(db, Access::Read)?;
    let s = stats::stats(&store.read()?, args.exact)?;
    let file_bytes = std::fs::metadata(db).map(|m| m.len()).unwrap_or(0);
    if args.json {
        super::output::json(&s.document(file_bytes))?;
        return Ok(0);
    }
    let mut t = String::new();
    let _ = writeln!(
        t,
        "{}: schema {}, generation {}, {:.1} MB",
        db.display(),
        s.schema_version,
        s.generation,
        file_bytes as f64 / 1e6
    );
    let _ = writeln!(t, "objects     {}", s.objects);
    let sets: Vec<String> = s.by_dataset.iter().map(|(k, v)| format!("{k} {v}")).collect();
    let _ = writeln!(t, "datasets    {}", sets.join(", "));
    let mut cats: Vec<(&String, &usize)> = s.by_category.iter().collect();
    cats.sort_by(|a, b| b.1.cmp(a.1).then(a.0.cmp(b.0)));
    let shown: Vec<String> =
        cats.iter().take(args.categories).map(|(k, v)| format!("{k} {v}")).collect();
    let more = cats.len().saturating_sub(args.categories);
    let _ = writeln!(
        t,
        "categories  {} ({}){}",
        cats.len(),
        shown.join(", "),
        if more > 0 { format!(" and {more} more") } else { String::new() }
    );
    let stages: Vec<String> = s.stages.iter().map(|(k, v)| format!("{k} {v}")).collect();
    let _ = writeln!(t, "stages      {}", stages.join(", "));
    let _ = writeln!(t, "grasps      {} ({} labelled)", s.grasps, s.labelled_grasps);
    let _ = writeln!(t, "P_F         {}", quartiles(&s.pf));
    let _ = writeln!(t, "best P_F    {} (per object)", quartiles(&s.best_pf));
    let tables: Vec<String> = s
        .tables
        .iter()
        .filter(|(_, b)| *b > 0)
        .map(|(k, b)| format!("{k} {:.1} MB", *b as f64 / 1e6))
        .collect();
    let m = &s.embedding_model;
    let _ = writeln!(
        t,
        "model       {} ({}){}",
        m.name,
        m.id,
        if m.default {
            String::new()
        } else {
            format!(
                ", this database's; new databases get {}: `dexnet build --model {}` re-embeds with it",
                crate::embed::model::SHIPPED_MODEL_NAME,
                crate::embed::model::SHIPPED_MODEL_NAME
            )
        }
    );
    let how = if args.exact { "in the file" } else { "of records; --exact for pages in the file" };
    let _ = writeln!(t, "tables      {} ({how})", tables.join(", "));
    super::output::lines(&t)?;
    Ok(0)
}

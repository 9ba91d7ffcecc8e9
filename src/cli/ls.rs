//! `dexnet ls`: one line (or one JSON object) per stored object, optionally filtered
//! (`--where`) and sorted (`--sort`).

use std::cmp::Ordering;
use std::path::Path;

use serde_json::{Value, json};

use crate::keys::glob_match;
use crate::store::{Access, Store};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Keep the objects for which FIELD OP VALUE holds (repeat to combine with "and"). Fields:
    /// key, dataset, category (`=` and `!=` take globs), faces, vertices, grasps, pf (the best
    /// P_F), watertight (yes/no), stage (`stage=quality`: has that stage). Operators: `=`, `!=`,
    /// `<`, `<=`, `>`, `>=`. An object without the field (no grasps yet) matches no comparison.
    /// Example: --where 'grasps<170' --where 'category=mug'.
    #[arg(long = "where", value_name = "FIELD OP VALUE")]
    filters: Vec<String>,
    /// Sort by a field (key, dataset, category, faces, vertices, grasps, pf); `-pf` for
    /// descending.
    #[arg(long, value_name = "FIELD", allow_hyphen_values = true)]
    sort: Option<String>,
    /// Print one JSON document.
    #[arg(long)]
    json: bool,
}

const FIELDS: &[&str] =
    &["key", "dataset", "category", "faces", "vertices", "grasps", "pf", "watertight", "stage"];

#[derive(Clone, Copy, Debug, PartialEq)]
enum Op {
    Eq,
    Ne,
    Lt,
    Le,
    Gt,
    Ge,
}

struct Filter {
    field: String,
    op: Op,
    value: String,
}

fn parse_filter(s: &str) -> anyhow::Result<Filter> {
    let ops = [
        ("<=", Op::Le),
        (">=", Op::Ge),
        ("!=", Op::Ne),
        ("=", Op::Eq),
        ("<", Op::Lt),
        (">", Op::Gt),
    ];
    let Some((at, text, op)) = ops
        .iter()
        .filter_map(|(t, op)| s.find(t).map(|i| (i, *t, *op)))
        .min_by_key(|(i, t, _)| (*i, std::cmp::Reverse(t.len())))
    else {
        anyhow::bail!("--where {s:?} has no operator: write FIELD OP VALUE, e.g. 'grasps<170'");
    };
    let field = s[..at].trim().to_ascii_lowercase();
    let value = s[at + text.len()..].trim().to_string();
    if !FIELDS.contains(&field.as_str()) {
        anyhow::bail!("--where {s:?}: unknown field {field:?}; fields: {}", FIELDS.join(", "));
    }
    if numeric(&field) && value.parse::<f64>().is_err() {
        anyhow::bail!("--where {s:?}: {field} takes a number, not {value:?}");
    }
    if !numeric(&field) && !matches!(op, Op::Eq | Op::Ne) {
        anyhow::bail!("--where {s:?}: {field} takes only = or !=");
    }
    Ok(Filter { field, op, value })
}

fn numeric(field: &str) -> bool {
    matches!(field, "faces" | "vertices" | "grasps" | "pf")
}

/// The value of `field` in one listed object (as `ls --json` prints it).
fn get<'a>(row: &'a Value, field: &str) -> &'a Value {
    match field {
        "pf" => &row["best_pf"],
        f => &row[f],
    }
}

fn holds(f: &Filter, row: &Value) -> bool {
    if f.field == "stage" {
        let has = row["stages"].as_array().is_some_and(|s| s.iter().any(|x| x == f.value.as_str()));
        return (f.op == Op::Eq) == has;
    }
    let v = get(row, &f.field);
    if f.field == "watertight" {
        let want = matches!(f.value.as_str(), "yes" | "true" | "1");
        return (f.op == Op::Eq) == (v.as_bool() == Some(want));
    }
    if numeric(&f.field) {
        let (Some(x), Ok(y)) = (v.as_f64(), f.value.parse::<f64>()) else { return false };
        return match f.op {
            Op::Eq => x == y,
            Op::Ne => x != y,
            Op::Lt => x < y,
            Op::Le => x <= y,
            Op::Gt => x > y,
            Op::Ge => x >= y,
        };
    }
    let text = v.as_str().unwrap_or("");
    (f.op == Op::Eq) == glob_match(&f.value, text)
}

fn compare(a: &Value, b: &Value) -> Ordering {
    match (a.as_f64(), b.as_f64()) {
        (Some(x), Some(y)) => x.total_cmp(&y),
        (Some(_), None) => Ordering::Less,
        (None, Some(_)) => Ordering::Greater,
        (None, None) => a.as_str().unwrap_or("").cmp(b.as_str().unwrap_or("")),
    }
}

pub fn run(db: &Path, args: &Args) -> anyhow::Result<i32> {
    let filters =
        args.filters.iter().map(|s| parse_filter(s)).collect::<anyhow::Result<Vec<_>>>()?;
    let sort = match args.sort.as_deref() {
        None => None,
        Some(s) => {
            let (desc, field) = s.strip_prefix('-').map_or((false, s), |f| (true, f));
            if !FIELDS.contains(&field) || matches!(field, "stage" | "watertight") {
                anyhow::bail!(
                    "--sort {s:?}: sort by key, dataset, category, faces, vertices, grasps or pf"
                );
            }
            Some((field.to_string(), desc))
        }
    };
    let store = Store::open(db, Access::Read)?;
    let r = store.read()?;
    let objects = r.objects()?;
    let total = objects.len();
    let mut rows = Vec::with_capacity(objects.len());
    for o in &objects {
        let s = r.summary(&o.key)?;
        let row = json!({
            "key": o.key,
            "dataset": o.dataset,
            "category": o.category,
            "vertices": o.stats.vertices,
            "faces": o.stats.faces,
            "watertight": o.stats.watertight,
            "stages": s.stages,
            "grasps": s.grasps,
            "best_pf": s.best_pf,
        });
        if filters.iter().all(|f| holds(f, &row)) {
            rows.push(row);
        }
    }
    if let Some((field, desc)) = &sort {
        // Objects without the field (no grasps yet) come last either way.
        rows.sort_by(|a, b| {
            let (x, y) = (get(a, field), get(b, field));
            match (x.is_null(), y.is_null()) {
                (false, true) => Ordering::Less,
                (true, false) => Ordering::Greater,
                _ if *desc => compare(x, y).reverse(),
                _ => compare(x, y),
            }
        });
    }
    if args.json {
        super::output::json(&json!({ "objects": rows }))?;
        return Ok(0);
    }
    let width =
        rows.iter().filter_map(|o| o["key"].as_str()).map(str::len).max().unwrap_or(3).max(3);
    let mut text = format!(
        "{:<width$}  {:<12}  {:>8}  {:>8}  {:<10}  {:>6}  {:>7}  {}\n",
        "key", "category", "vertices", "faces", "watertight", "grasps", "best_pf", "stages"
    );
    let dash = || "-".to_string();
    for o in &rows {
        let stages: Vec<&str> =
            o["stages"].as_array().into_iter().flatten().filter_map(Value::as_str).collect();
        text.push_str(&format!(
            "{:<width$}  {:<12}  {:>8}  {:>8}  {:<10}  {:>6}  {:>7}  {}\n",
            o["key"].as_str().unwrap_or(""),
            o["category"].as_str().unwrap_or("-"),
            o["vertices"].as_u64().unwrap_or(0),
            o["faces"].as_u64().unwrap_or(0),
            if o["watertight"].as_bool() == Some(true) { "yes" } else { "no" },
            o["grasps"].as_u64().map_or_else(dash, |g| g.to_string()),
            o["best_pf"].as_f64().map_or_else(dash, |p| format!("{p:.3}")),
            stages.join(",")
        ));
    }
    if filters.is_empty() {
        text.push_str(&format!("{total} objects\n"));
    } else {
        text.push_str(&format!("{} of {total} objects\n", rows.len()));
    }
    super::output::lines(&text)?;
    Ok(0)
}

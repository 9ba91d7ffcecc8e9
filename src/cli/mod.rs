//! The command line: clap structs, one file per subcommand, and the only place that prints,
//! sets exit codes or uses anyhow. Errors print once, as one sentence with its causes, on stderr.

mod build;
mod check;
mod experiment;
mod export;
mod import;
mod init;
mod ls;
mod merge;
mod migrate;
mod output;
mod plan;
mod progress;
mod release;
mod render;
mod rm;
mod sdf;
mod show;
mod similar;

use std::path::PathBuf;

use clap::{Parser, Subcommand};

/// dexnet: a Dex-Net 1.0 dataset in one embedded database.
#[derive(Parser, Debug)]
#[command(name = "dexnet", version, about, long_about = None)]
pub struct Cli {
    /// The database file.
    #[arg(long, global = true, env = "DEXNET_DB", default_value = "./dexnet.redb")]
    db: PathBuf,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Create an empty database.
    Init(init::Args),
    /// Import mesh files or folders (OBJ, OFF, PLY, STL).
    Import(import::Args),
    /// Compute what is missing: SDF, grasps, P_F, features, embeddings, similarity index.
    Build(build::Args),
    /// List the objects.
    Ls(ls::Args),
    /// Remove objects and everything derived from them.
    Rm(rm::Args),
    /// Show one object's metadata and stages.
    Show(show::Args),
    /// The nearest stored objects by shape embedding.
    Similar(similar::Args),
    /// Compute the signed distance grid of a mesh file (no database needed).
    Sdf(sdf::Args),
    /// Verify every record and cross-reference.
    Check(check::Args),
    /// Fold shard databases built with `build --shard` into this one.
    Merge(merge::Args),
    /// Robust grasp planning on one object: the correlated bandit (or Thompson, uniform).
    Plan(plan::Args),
    /// The paper's convergence study: every policy on held-out objects, CSV and plots.
    Experiment(experiment::Args),
    /// Grasp tables for other tools (csv, npz, ACRONYM HDF5, GraspNet, OBJ meshes).
    Export(export::Args),
    /// Named, reproducible versions of the dataset.
    Release(release::Args),
    /// A picture of an object with its best grasps (PNG).
    Render(render::Args),
    /// Upgrade the database to this version's schema.
    Migrate(migrate::Args),
}

/// Where the last panic happened (source file), to tell damage met inside redb from our bugs.
static PANIC_FILE: std::sync::Mutex<String> = std::sync::Mutex::new(String::new());

/// Parses the command line, runs the command, and returns the process exit code: 0 on success,
/// 1 on an error, 2 on a usage error.
pub fn run() -> i32 {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { 2 } else { 0 };
        }
    };
    // A panic is a bug, but the user still gets one sentence and exit code 1, not a backtrace.
    // Redb trusts the pages of large files it reads (verifying them costs a full read), so a
    // panic inside redb means the file is damaged, and the user is told so.
    std::panic::set_hook(Box::new(|info| {
        if let (Some(loc), Ok(mut l)) = (info.location(), PANIC_FILE.lock()) {
            *l = loc.file().to_string();
        }
    }));
    let result = std::panic::catch_unwind(|| dispatch(&cli));
    match result {
        Ok(Ok(code)) => code,
        Ok(Err(e)) => {
            if output::is_broken_pipe(&e) {
                return 0;
            }
            eprintln!("dexnet: {e:#}");
            1
        }
        Err(panic) => {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            let in_redb = PANIC_FILE.lock().map(|f| f.contains("redb-")).unwrap_or(false);
            if in_redb {
                eprintln!(
                    "dexnet: database {} is damaged ({what}); `dexnet check` lists the problems",
                    cli.db.display()
                );
            } else {
                eprintln!(
                    "dexnet: internal error while working on {}: {what}; please report it",
                    cli.db.display()
                );
            }
            1
        }
    }
}

fn dispatch(cli: &Cli) -> anyhow::Result<i32> {
    match &cli.command {
        Command::Init(a) => init::run(&cli.db, a),
        Command::Import(a) => import::run(&cli.db, a),
        Command::Build(a) => build::run(&cli.db, a),
        Command::Ls(a) => ls::run(&cli.db, a),
        Command::Rm(a) => rm::run(&cli.db, a),
        Command::Show(a) => show::run(&cli.db, a),
        Command::Similar(a) => similar::run(&cli.db, a),
        Command::Sdf(a) => sdf::run(&cli.db, a),
        Command::Check(a) => check::run(&cli.db, a),
        Command::Merge(a) => merge::run(&cli.db, a),
        Command::Plan(a) => plan::run(&cli.db, a),
        Command::Experiment(a) => experiment::run(&cli.db, a),
        Command::Export(a) => export::run(&cli.db, a),
        Command::Release(a) => release::run(&cli.db, a),
        Command::Render(a) => render::run(&cli.db, a),
        Command::Migrate(a) => migrate::run(&cli.db, a),
    }
}

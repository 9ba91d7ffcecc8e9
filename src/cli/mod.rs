//! The command line: clap structs, one file per subcommand, and the only place that prints,
//! sets exit codes or uses anyhow. Errors print once, as one sentence with its causes, on stderr.

mod build;
mod check;
mod compact;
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
mod serve;
mod shards;
mod show;
mod similar;
mod stats;

use std::path::PathBuf;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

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
    /// The dataset at a glance: objects per dataset and category, stages, grasps, P_F, sizes.
    Stats(stats::Args),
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
    /// An array's shard files: which are complete, partial or missing, and what to resubmit.
    Shards(shards::Args),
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
    /// Give the space freed by `rm` and rebuilds back to the disk (rewrites the file in place).
    Compact(compact::Args),
    /// A read-only web viewer: objects, grasps, the hand, SDF slices, similar objects, plans.
    Serve(serve::Args),
    /// Print a shell completion script (bash, zsh, fish, elvish, powershell).
    Completions(CompletionsArgs),
    /// Print the manual page (roff): `dexnet man > dexnet.1; man ./dexnet.1`.
    Man(ManArgs),
}

#[derive(clap::Args, Debug)]
struct CompletionsArgs {
    /// The shell: `dexnet completions bash > ~/.local/share/bash-completion/completions/dexnet`.
    shell: clap_complete::Shell,
}

#[derive(clap::Args, Debug)]
struct ManArgs {}

/// `dexnet --version`: the release, the schema version it reads and writes, and the commit.
pub fn version() -> String {
    format!(
        "{} (schema {}, commit {})",
        env!("CARGO_PKG_VERSION"),
        crate::store::SCHEMA_VERSION,
        env!("DEXNET_COMMIT")
    )
}

/// The clap command with the full version line.
fn command() -> clap::Command {
    // Built once per process; clap keeps a `&'static str`.
    Cli::command().version(&*Box::leak(version().into_boxed_str()))
}

/// Where the last panic happened (source file), to tell damage met inside redb from our bugs.
static PANIC_FILE: std::sync::Mutex<String> = std::sync::Mutex::new(String::new());

/// Parses the command line, runs the command, and returns the process exit code: 0 on success,
/// 1 on an error, 2 on a usage error.
pub fn run() -> i32 {
    let cli = match command().try_get_matches().and_then(|m| Cli::from_arg_matches(&m)) {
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
            match disk_full_sentence(&e) {
                Some(sentence) => eprintln!("dexnet: {sentence}"),
                None => eprintln!("dexnet: {e:#}"),
            }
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

/// Whether the disk filling up is what stopped the command, however deep in the error's chain
/// the I/O error sits (redb's errors keep theirs as a variant, not as a source).
pub(crate) fn is_disk_full(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<crate::store::DiskFull>().is_some()
            || c.downcast_ref::<std::io::Error>().is_some_and(crate::store::is_disk_full)
            || matches!(c.downcast_ref::<redb::Error>(),
                        Some(redb::Error::Io(io)) if crate::store::is_disk_full(io))
    })
}

/// A full disk, told as one sentence: the store's, which names the database and says a rerun
/// resumes, or else the outermost message with what to do.
fn disk_full_sentence(e: &anyhow::Error) -> Option<String> {
    if let Some(d) = e.chain().find_map(|c| c.downcast_ref::<crate::store::DiskFull>()) {
        return Some(d.to_string());
    }
    is_disk_full(e)
        .then(|| format!("{e}: the disk is full; free some space, then run the same command again"))
}

fn dispatch(cli: &Cli) -> anyhow::Result<i32> {
    match &cli.command {
        Command::Init(a) => init::run(&cli.db, a),
        Command::Import(a) => import::run(&cli.db, a),
        Command::Build(a) => build::run(&cli.db, a),
        Command::Ls(a) => ls::run(&cli.db, a),
        Command::Stats(a) => stats::run(&cli.db, a),
        Command::Rm(a) => rm::run(&cli.db, a),
        Command::Show(a) => show::run(&cli.db, a),
        Command::Similar(a) => similar::run(&cli.db, a),
        Command::Sdf(a) => sdf::run(&cli.db, a),
        Command::Check(a) => check::run(&cli.db, a),
        Command::Merge(a) => merge::run(&cli.db, a),
        Command::Shards(a) => shards::run(&cli.db, a),
        Command::Plan(a) => plan::run(&cli.db, a),
        Command::Experiment(a) => experiment::run(&cli.db, a),
        Command::Export(a) => export::run(&cli.db, a),
        Command::Release(a) => release::run(&cli.db, a),
        Command::Render(a) => render::run(&cli.db, a),
        Command::Migrate(a) => migrate::run(&cli.db, a),
        Command::Compact(a) => compact::run(&cli.db, a),
        Command::Serve(a) => serve::run(&cli.db, a),
        Command::Completions(a) => {
            let mut out = Vec::new();
            clap_complete::generate(a.shell, &mut command(), "dexnet", &mut out);
            output::bytes(&out)?;
            Ok(0)
        }
        Command::Man(_) => {
            let mut out = Vec::new();
            clap_mangen::Man::new(command()).render(&mut out)?;
            output::bytes(&out)?;
            Ok(0)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every option and argument of every command says what it is for in `--help`.
    #[test]
    fn every_option_has_help_text() {
        fn walk(cmd: &clap::Command, path: &str, missing: &mut Vec<String>) {
            for a in cmd.get_arguments() {
                let id = a.get_id().as_str();
                if matches!(id, "help" | "version") {
                    continue;
                }
                if a.get_help().is_none() && a.get_long_help().is_none() {
                    missing.push(format!("{path} {id}"));
                }
            }
            for sub in cmd.get_subcommands() {
                if sub.get_about().is_none() {
                    missing.push(format!("{path} {} (the command)", sub.get_name()));
                }
                walk(sub, &format!("{path} {}", sub.get_name()), missing);
            }
        }
        let mut missing = Vec::new();
        walk(&command(), "dexnet", &mut missing);
        assert!(missing.is_empty(), "no help text: {missing:#?}");
        command().debug_assert();
    }

    /// The store's sentence, however the pipeline wrapped it; an output file's full disk gets
    /// the outermost message and what to do; anything else prints as before.
    #[test]
    fn a_full_disk_is_one_sentence() {
        use crate::pipeline::stage::StageError;
        use crate::store::{DiskFull, StoreError};
        use std::io::{Error, ErrorKind};
        let full = || Error::from(ErrorKind::StorageFull);
        let store = StoreError::DiskFull(DiskFull { path: "/d/x.redb".into(), source: full() });
        let e = anyhow::Error::from(StageError::Store(store)).context("cannot build x");
        let s = disk_full_sentence(&e).unwrap();
        assert!(s.starts_with("the disk holding /d/x.redb is full;"), "{s}");
        assert!(!s.contains("cannot build"), "{s}");
        // Before the store names the file (an error met outside this module's write paths).
        let e = anyhow::Error::from(StoreError::Db(redb::Error::Io(full())));
        assert!(disk_full_sentence(&e).unwrap().contains("the disk is full"));
        let e = anyhow::Error::from(full()).context("cannot write out.npy");
        let s = disk_full_sentence(&e).unwrap();
        assert!(s.starts_with("cannot write out.npy: the disk is full;"), "{s}");
        let e = anyhow::Error::from(Error::from(ErrorKind::NotFound)).context("cannot read x");
        assert_eq!(disk_full_sentence(&e), None);
    }

    #[test]
    fn the_version_names_the_schema_and_the_commit() {
        let v = version();
        assert!(v.starts_with(env!("CARGO_PKG_VERSION")), "{v}");
        assert!(v.contains(&format!("schema {}", crate::store::SCHEMA_VERSION)), "{v}");
        assert!(v.contains("commit "), "{v}");
    }
}

//! `dexnet serve [--release NAME] [--port 8080] [--bind 127.0.0.1] [--experiment DIR]`: the
//! read-only web viewer ([`crate::serve`]); prints its URL and answers until stopped (Ctrl-C).

use std::path::{Path, PathBuf};

use crate::serve::{Running, ServeOptions, Viewer};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Show this release's frozen contents instead of the live dataset.
    #[arg(long)]
    release: Option<String>,
    /// Port to listen on (0: any free port; the URL printed says which).
    #[arg(long, default_value_t = 8080)]
    port: u16,
    /// Address to listen on: loopback unless told otherwise (0.0.0.0 serves every interface).
    #[arg(long, default_value = "127.0.0.1")]
    bind: String,
    /// An experiment's output folder (`dexnet experiment --out DIR`) whose plots to show.
    #[arg(long)]
    experiment: Option<PathBuf>,
    /// Requests answered at once.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u16).range(1..=256))]
    workers: u16,
}

pub fn run(db: &Path, args: &Args) -> anyhow::Result<i32> {
    let viewer = Viewer::new(ServeOptions {
        db: db.to_path_buf(),
        shown: db.display().to_string(),
        release: args.release.clone(),
        bind: args.bind.clone(),
        port: args.port,
        experiment: args.experiment.clone(),
        workers: usize::from(args.workers),
    })?;
    let running = Running::bind(viewer)?;
    super::output::lines(&format!(
        "dexnet serve: {} (read-only; Ctrl-C stops it)\n",
        running.url()
    ))?;
    running.run();
    Ok(0)
}

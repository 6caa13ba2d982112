//! `dexco report`: redraw a run's figures, summary.md and index.html from its store.

use super::{Failure, SharedStore, open_run_store};
use std::path::PathBuf;

/// The arguments of `dexco report`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The run directory.
    pub dir: PathBuf,
    /// Also render the best and baseline hands again (report/media/: strip, video, episode.json).
    #[arg(long)]
    pub render: bool,
    #[command(flatten)]
    pub shared: SharedStore,
}

/// Runs `dexco report`.
pub fn run(args: Args) -> Result<(), Failure> {
    let Args {
        dir,
        render,
        shared,
    } = args;
    let opts = shared.options(None)?;
    let store = open_run_store(&dir, &opts)?;
    let record = super::open_record(&dir, &store)?;
    crate::pipeline::write_outputs(&record, &mut |line| println!("{line}")).map_err(|e| {
        if e.is_store_input() {
            Failure::input(e)
        } else {
            Failure::internal(e)
        }
    })?;
    let p = record.provenance();
    if p.is_stale() {
        eprintln!("{}", p.line());
    } else {
        println!("{}", p.line());
    }
    if render {
        crate::report::media::render_for_run(&record, &mut |line| eprintln!("{line}"));
    }
    println!("wrote {}", dir.join("report").display());
    Ok(())
}

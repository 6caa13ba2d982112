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
    let text = store
        .config()
        .map_err(Failure::internal)?
        .ok_or_else(|| Failure::input("the run store has no config"))?;
    // The summary needs the whole config; a run written by another dexco version may not parse (the
    // HTML page alone reads it tolerantly, `RunView`), which is the user's input, not a bug.
    let cfg: crate::pipeline::CodesignConfig = toml::from_str(&text).map_err(|e| {
        Failure::input(format!(
            "{}: the run's stored config does not parse with this dexco version ({}); rebuild the report with the dexco that wrote the run",
            dir.display(),
            e.message().trim()
        ))
    })?;
    let hand =
        crate::run::hand_file::run_hand(&store, (cfg.hand.as_deref(), cfg.hand_map.as_deref()))
            .map_err(Failure::input)?;
    crate::pipeline::write_outputs(&store, &cfg, &hand, &dir).map_err(|e| {
        if e.is_store_input() {
            Failure::input(e)
        } else {
            Failure::internal(e)
        }
    })?;
    match crate::run::provenance::provenance(&store) {
        Ok(p) if p.is_stale() => eprintln!("{}", p.line()),
        Ok(p) => println!("{}", p.line()),
        Err(e) => eprintln!("dexco: the run's evaluator could not be read: {e}"),
    }
    if render {
        crate::report::media::render_for_run(&store, &dir, &mut |line| eprintln!("{line}"));
    }
    println!("wrote {}", dir.join("report").display());
    Ok(())
}

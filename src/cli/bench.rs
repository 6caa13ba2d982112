//! `dexco bench`: measure physics throughput against a plain MuJoCo step loop, and the controllers' cost per step.

use super::{Failure, SharedStore, load_settings};
use crate::settings::Preset;

/// The arguments of `dexco bench`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Repetitions of each measurement (medians are reported).
    #[arg(long, default_value_t = 5, allow_negative_numbers = true)]
    pub repeats: usize,
    /// Controller settings, as for `evaluate`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Also time DIAL-MPC control steps at the `dial.*` settings (≈ 3 s each at the defaults).
    #[arg(long)]
    pub dial: bool,
    /// Instead of physics: time claim-and-complete round trips on this PostgreSQL store (in a study of their
    /// own, `bench-<host>-<pid>`).
    #[arg(long, value_name = "URL")]
    pub store: Option<String>,
    /// Instead of physics: measure (effect/sd)² per CPU-second of the paper's hand against the baseline on set10's
    /// ten objects, at episode lengths 2, 4 and 6 s and at K and K/2 MPPI samples, with common random numbers and
    /// without, on one rollout thread; the episodes go to DIR/episodes.csv as they finish (a rerun resumes), the
    /// table to DIR/table.csv and standard output.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["store", "dial"])]
    pub info_per_cpu: Option<std::path::PathBuf>,
    /// Seeds per object of `--info-per-cpu` (seeds 0, 1, …).
    #[arg(long, default_value_t = 2, requires = "info_per_cpu")]
    pub info_seeds: u64,
    /// Instead of physics: compare, at the same budget of evaluations on the morphology preset's stage-2 problem
    /// (finger count, thumb opposition, palm width and the paper's levers), Bayesian optimisation with the finger
    /// count rounded, random search and one Bayesian optimisation per finger count; each pick is judged on
    /// held-out pairs beside the baseline and the paper's hand. Rows go to DIR/*.jsonl as they finish (a rerun
    /// resumes), the table to DIR/table.md and standard output.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["store", "dial", "info_per_cpu"])]
    pub search_strategies: Option<std::path::PathBuf>,
    /// Independent repeats (search seeds) of `--search-strategies`.
    #[arg(long, default_value_t = crate::bench::search::REPEATS, requires = "search_strategies")]
    pub strategy_repeats: usize,
}

/// Runs `dexco bench`: physics and controllers, or with `--store` the store's round trips.
pub fn run(args: Args) -> Result<(), Failure> {
    let Args {
        repeats,
        set,
        dial,
        store,
        info_per_cpu,
        info_seeds,
        search_strategies,
        strategy_repeats,
    } = args;
    if !(1..=1000).contains(&repeats) {
        return Err(Failure::input(format!(
            "--repeats {repeats} is out of range [1, 1000]"
        )));
    }
    if !(1..=100).contains(&info_seeds) {
        return Err(Failure::input(format!(
            "--info-seeds {info_seeds} is out of range [1, 100]"
        )));
    }
    if !(1..=100).contains(&strategy_repeats) {
        return Err(Failure::input(format!(
            "--strategy-repeats {strategy_repeats} is out of range [1, 100]"
        )));
    }
    if let Some(dir) = search_strategies {
        let plan = crate::bench::search::Plan {
            repeats: strategy_repeats,
            ..crate::bench::search::Plan::committed()
        };
        let threads = load_settings(Preset::Default, &set)?.threads;
        return crate::bench::search::run(&dir, &plan, threads)
            .map(|_| ())
            .map_err(Failure::internal);
    }
    if let Some(dir) = info_per_cpu {
        let settings = load_settings(Preset::Default, &set)?;
        return crate::bench::info::run(&settings, &dir, info_seeds).map_err(Failure::internal);
    }
    match store {
        Some(url) => round_trips(&url, repeats),
        None => {
            let settings = load_settings(Preset::Default, &set)?;
            crate::bench::run(&settings, repeats, dial).map_err(Failure::internal)
        }
    }
}

/// Claim-and-complete round trips on the PostgreSQL store at `url`, in a study of their own.
fn round_trips(url: &str, repeats: usize) -> Result<(), Failure> {
    SharedStore {
        store: Some(url.to_string()),
        study: None,
        lease: None,
    }
    .options(None)?;
    let study = format!("bench-{}", crate::store::worker_name().replace(':', "-"));
    let s = crate::store::Store::connect(url, &study, std::time::Duration::from_secs(10))
        .map_err(Failure::internal)?;
    let n = 100 * repeats;
    let t = crate::worker::bench_round_trip(&s, n).map_err(Failure::internal)?;
    let (median, p90, max) = crate::bench::round_trip_summary(t);
    println!(
        "claim-and-complete round trip on {url} (study {study}), {} trips: median {:.2} ms, p90 {:.2} ms, max {:.2} ms",
        n, median, p90, max
    );
    Ok(())
}

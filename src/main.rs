//! `dexco`: the command-line entry point. Library code returns errors; only this turns them into exit codes.

use clap::Parser;

fn main() {
    // Bad arguments get one line and exit code 2, like every other bad input; help and version print as usual.
    let cli = match dexco::cli::Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => e.exit(),
        Err(e) => {
            // clap's message may span lines (a list of missing arguments, a tip, the usage): keep its own lines,
            // up to the usage, on one.
            let text = e.to_string();
            let line = text
                .lines()
                .map(str::trim)
                .take_while(|l| !l.starts_with("Usage:") && !l.starts_with("For more information"))
                .filter(|l| !l.is_empty() && !l.starts_with("tip:"))
                .collect::<Vec<_>>()
                .join(" ");
            eprintln!("dexco: {line}");
            std::process::exit(2);
        }
    };
    init_logging(cli.verbose);
    if let Err(failure) = dexco::cli::run(cli) {
        eprintln!("dexco: error: {}", failure.message);
        std::process::exit(failure.code);
    }
}

/// Sends the library's `tracing` events to standard error: warnings by default, dexco's debug events with
/// `--verbose`, or whatever `RUST_LOG` asks for.
fn init_logging(verbose: bool) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| EnvFilter::new(if verbose { "warn,dexco=debug" } else { "warn" }));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .without_time()
        .with_target(false)
        .init();
}

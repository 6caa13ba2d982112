//! `dexco`: the command-line entry point. Library code returns errors; only this turns them into exit codes.

use clap::Parser;

fn main() {
    // Bad arguments get one line and exit code 2, like every other bad input; help and version print as usual.
    let cli = match dexco::cli::Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => e.exit(),
        Err(e) => {
            let text = e.to_string();
            let first = text.lines().next().unwrap_or("bad arguments");
            eprintln!("dexco: {first}");
            std::process::exit(2);
        }
    };
    if let Err(failure) = dexco::cli::run(cli) {
        eprintln!("dexco: error: {}", failure.message);
        std::process::exit(failure.code);
    }
}

//! Logging: `--verbose` or `RUST_LOG` turn on dexco's debug events on stderr; without them stderr stays quiet.

mod common;

/// `--verbose` (or `RUST_LOG=debug`) sends the library's debug events to standard error; without either a short
/// evaluation writes nothing there, so its normal output is unchanged.
#[test]
fn verbose_logs_debug_events_to_stderr_and_quiet_logs_none() {
    let run = |verbose: bool, rust_log: Option<&str>| {
        let mut cmd = common::dexco_command();
        if verbose {
            cmd.arg("--verbose");
        }
        cmd.args([
            "evaluate",
            "--object",
            "cube",
            "--set",
            "episode.steps=1",
            "--set",
            "mppi.samples=4",
        ]);
        cmd.env_remove("RUST_LOG");
        if let Some(filter) = rust_log {
            cmd.env("RUST_LOG", filter);
        }
        let out = cmd.output().unwrap();
        assert!(out.status.success(), "{out:?}");
        (
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let event = "setting mppi.samples = 4 (the default preset's is 20)";
    let (quiet_out, quiet) = run(false, None);
    assert_eq!(quiet, "", "stderr without --verbose");
    for (verbose, rust_log) in [(true, None), (false, Some("debug"))] {
        let (out, err) = run(verbose, rust_log);
        assert!(
            err.contains(event),
            "--verbose {verbose}, RUST_LOG {rust_log:?}: {err:?}"
        );
        // Logging goes to stderr only: stdout is what it is without it (but for the wall time).
        let table = |s: &str| s.lines().next().map(str::to_string);
        assert_eq!(table(&out), table(&quiet_out));
    }
}

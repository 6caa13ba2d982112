//! A statistic that cannot be computed — an sd over one pair, an interval over one object — is printed as "—"
//! with the reason, never as NaN or ∞: in `codesign`'s lines, `summary.md`, `index.html`, the stage-1 figure, `dexco compare` and
//! `dexco evaluate`. A tiny run has one held-out pair, so every stage-3 statistic but the mean is such a one.

mod common;

use common::tiny::LEAST;

/// Asserts that `text` (what `what` printed) shows no NaN or infinity, and shows `dash` where one would be.
fn no_nan(what: &str, text: &str, dash: &str) {
    for bad in ["NaN", "-inf", "+inf", "−∞", "+∞"] {
        assert!(!text.contains(bad), "{what} prints {bad}:\n{text}");
    }
    assert!(text.contains(dash), "{what} does not print {dash}:\n{text}");
}

#[test]
fn statistics_of_one_pair_are_printed_as_a_dash_with_the_reason() {
    let tmp = tempfile::tempdir().unwrap();
    let (run, stdout) = LEAST.run_in(tmp.path());
    no_nan("codesign", &stdout, "95% CI — (one pair)");
    no_nan(
        "codesign",
        &stdout,
        "sd over the pairs DIAL-MPC — (one pair)",
    );

    let summary = std::fs::read_to_string(run.join("report/summary.md")).unwrap();
    no_nan("summary.md", &summary, "| — (one pair) |");
    // The stage-3 hands' table: an sd over one pair.
    no_nan("summary.md", &summary, " ± — (one pair) |");
    let html = std::fs::read_to_string(run.join("report/index.html")).unwrap();
    no_nan("index.html", &html, "— (one pair)");
    // The stage-1 figure's label of a pick confirmed on too few objects for an interval.
    let svg = std::fs::read_to_string(run.join("report/stage1.svg")).unwrap();
    no_nan("stage1.svg", &svg, "[— (");

    let (code, out, err) =
        common::dexco(&["compare", run.to_str().unwrap(), run.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    no_nan("dexco compare", &out, "over 1 pairs (95% CI — (one pair),");

    let (code, out, err) = common::dexco(&[
        "evaluate",
        "--object",
        "cube",
        "--episodes",
        "1",
        "--set",
        "episode.steps=3",
        "--set",
        "mppi.samples=4",
        "--set",
        "mppi.horizon=4",
    ]);
    assert_eq!(code, 0, "{err}");
    no_nan("dexco evaluate", &out, "± — (one episode)");
}

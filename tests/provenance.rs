//! A committed run made on an older evaluator is flagged stale by `dexco report`: on the terminal, in
//! `summary.md` and on `index.html`.

#[path = "common/tiny.rs"]
mod tiny;

use std::path::Path;

/// `results/study` as committed (made before 2026-12-16: centre weight 100, ω_target 0.5 rad/s) copied into a
/// temporary run directory, so that the report does not rewrite the committed one.
fn committed_study() -> tempfile::TempDir {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("results/study");
    let dir = tempfile::tempdir().unwrap();
    for file in ["runs.sqlite", "config.toml", "best_design.toml"] {
        std::fs::copy(src.join(file), dir.path().join(file)).unwrap();
    }
    dir
}

#[test]
fn the_committed_study_is_reported_stale_with_the_settings_that_changed() {
    let dir = committed_study();
    let out = tiny::dexco()
        .arg("report")
        .arg(dir.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let line = stderr
        .lines()
        .find(|l| l.starts_with("STALE"))
        .unwrap_or_else(|| panic!("no STALE line: {stderr}"));
    assert!(
        line.contains("reward.w_center: 100.0 → 100000.0")
            && line.contains("reward.omega_target: [0.0,0.0,0.5] → [0.0,0.0,0.7]"),
        "{line}"
    );
    let summary = std::fs::read_to_string(dir.path().join("report/summary.md")).unwrap();
    assert!(summary.contains(line), "{summary}");
    let page = std::fs::read_to_string(dir.path().join("report/index.html")).unwrap();
    assert!(
        page.contains("<p class=\"note\">STALE: this run was made on an older"),
        "{page}"
    );
}

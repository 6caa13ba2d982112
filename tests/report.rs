//! The report page of a real (tiny) codesign run, opened in headless Chromium (Debian's `chromium`, which
//! `.ci/run` installs): no console message (script errors, pictures that do not load), a screenshot that is not
//! blank, every linked file present; and the same check catching a script error and a missing figure.

mod common;

use common::dexco_command;
use common::tiny::Tiny;
use std::path::{Path, PathBuf};
use std::process::Command;

const TINY: Tiny = Tiny {
    threads: 2,
    parallel_designs: 2,
    friction_objects: &["set10:0", "set10:1"],
    params: &["tip_friction", "tip_length_scale"],
    steps: 20,
    stage3_steps: 10,
    fingertips: &[0.7, 1.8],
};

/// Every `src="…"` and `href="…"` of a page that names a local file.
fn linked_files(html: &str) -> Vec<String> {
    let mut out = Vec::new();
    for attr in ["src=\"", "href=\""] {
        let mut rest = html;
        while let Some(i) = rest.find(attr) {
            rest = &rest[i + attr.len()..];
            let Some(j) = rest.find('"') else { break };
            let link = &rest[..j];
            let external = ["http:", "https:", "data:", "mailto:", "#", "javascript:"]
                .iter()
                .any(|p| link.starts_with(p));
            if !external && !link.is_empty() {
                out.push(link.to_string());
            }
            rest = &rest[j..];
        }
    }
    out
}

/// What Chromium saw of a page: its console messages and a screenshot.
struct Visit {
    console: Vec<String>,
    screenshot: PathBuf,
}

/// Opens `page` in headless Chromium from disk, as a reader would, and takes a screenshot. Chromium prints
/// each console message (script errors included, as `Uncaught …`) to stderr with `--enable-logging=stderr`.
fn visit(page: &Path, shot: &Path) -> Visit {
    let profile = tempfile::tempdir().unwrap();
    let url = format!("file://{}", page.canonicalize().unwrap().display());
    let out = Command::new("chromium")
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--hide-scrollbars",
            "--enable-logging=stderr",
            "--v=0",
            "--window-size=1300,2400",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .arg(format!("--screenshot={}", shot.display()))
        .arg(&url)
        .output()
        .expect("chromium (Debian package chromium) must be installed");
    assert!(out.status.success(), "chromium failed on {url}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    Visit {
        console: stderr
            .lines()
            .filter(|l| l.contains(":CONSOLE"))
            .map(String::from)
            .collect(),
        screenshot: shot.to_path_buf(),
    }
}

/// Share of pixels that are not near-white, and the number of distinct colours (a blank page has one).
fn ink(png_path: &Path) -> (f64, usize) {
    let decoder = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(png_path).unwrap(),
    ));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    let channels = info.color_type.samples();
    let px: Vec<&[u8]> = buf[..info.buffer_size()].chunks(channels).collect();
    let inked = px
        .iter()
        .filter(|p| p[..3].iter().any(|&v| v < 230))
        .count();
    let mut colours: Vec<[u8; 3]> = px.iter().map(|p| [p[0], p[1], p[2]]).collect();
    colours.sort_unstable();
    colours.dedup();
    (inked as f64 / px.len() as f64, colours.len())
}

fn missing_links(page: &Path) -> Vec<String> {
    let html = std::fs::read_to_string(page).unwrap();
    let dir = page.parent().unwrap();
    linked_files(&html)
        .into_iter()
        .filter(|l| !dir.join(l).is_file())
        .collect()
}

fn tiny_run() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let (_, stdout) = TINY.run_in(dir.path());
    // Not a terminal: one progress line per finished evaluation (2 baselines + 2 parameters × 3 in stage 1).
    let stage1: Vec<&str> = stdout
        .lines()
        .filter(|l| l.starts_with("stage 1: "))
        .collect();
    let counted: Vec<&str> = stage1
        .iter()
        .filter(|l| l.contains(" done"))
        .copied()
        .collect();
    assert_eq!(counted.len(), 8, "{stdout}");
    assert!(
        counted[7].starts_with("stage 1: 8/8 done") && counted[7].contains("ETA"),
        "{stdout}"
    );
    dir
}

#[test]
fn the_report_page_opens_in_chromium_with_every_file_and_no_console_message() {
    let dir = tiny_run();
    let run = dir.path().join("run");
    let page = run.join("report").join("index.html");
    let html = std::fs::read_to_string(&page).unwrap();
    // What the page must show.
    for part in [
        "media/strip.png",
        "media/rollout.mp4",
        "../best_design.toml",
        "../best_scene.xml",
        "damping_friction.png",
        "tip_damping.png",
        "fingertips.png",
        "importance.png",
        "friction_objects.png",
        "stage3.png",
        "stage3_hands.png",
        "Stage 1: each parameter alone",
        "Active parameters",
        "Paired differences best − baseline",
        "config.toml (resolved)",
    ] {
        assert!(html.contains(part), "index.html lacks {part}");
    }
    assert_eq!(missing_links(&page), Vec::<String>::new());
    // Fig. 4's sweep: each finger alone at each value, the other fingers at the baseline, on stage 1's pairs.
    let db = rusqlite::Connection::open(run.join("runs.sqlite")).unwrap();
    let pairs_of = |search: &str| -> String {
        db.query_row(
            "SELECT objects || seeds FROM evaluations WHERE search = ?1 ORDER BY step LIMIT 1",
            [search],
            |r| r.get(0),
        )
        .unwrap()
    };
    let baseline_pairs = pairs_of("stage1/baseline");
    for finger in ["ff", "mf", "rf", "th"] {
        let search = format!("fingertips/tip_length_scale.{finger}");
        let mut stmt = db
            .prepare("SELECT step, status, design FROM evaluations WHERE search = ?1 ORDER BY step")
            .unwrap();
        let rows: Vec<(i64, String, String)> = stmt
            .query_map([&search], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))
            .unwrap()
            .map(Result::unwrap)
            .collect();
        assert_eq!(rows.len(), 2, "{search}: {rows:?}");
        for ((step, status, design), want) in rows.iter().zip([0.7, 1.8]) {
            assert_eq!(status, "ok", "{search}#{step}");
            let d: serde_json::Value = serde_json::from_str(design).unwrap();
            for other in ["ff", "mf", "rf", "th"] {
                let v = d[format!("tip_length_scale.{other}")].as_f64().unwrap();
                let expect = if other == finger { want } else { 1.0 };
                assert!((v - expect).abs() < 1e-9, "{search}#{step}: {other} = {v}");
            }
        }
        assert_eq!(
            pairs_of(&search),
            baseline_pairs,
            "{search} on stage 1's pairs"
        );
    }
    // Importance comes from the stage-2 surrogate, its method named, one row per searched parameter.
    let summary = std::fs::read_to_string(run.join("report").join("summary.md")).unwrap();
    let importance = summary
        .split("## Parameter importance (stage 2's surrogate)")
        .nth(1)
        .expect("summary.md has the importance section");
    assert!(
        importance.contains("Method: Sobol' indices of the stage-2 GP's posterior mean"),
        "{importance}"
    );
    let rows = importance
        .lines()
        .take_while(|l| !l.starts_with("## "))
        .filter(|l| l.starts_with("| tip_"))
        .count();
    assert!(rows >= 1, "{importance}");
    // Every figure summary.md lists exists and is on the page; a figure it says was not drawn is not there.
    let listed = summary
        .lines()
        .find(|l| l.starts_with("Figures ("))
        .expect("summary.md lists its figures");
    let figures: Vec<&str> = listed.split('`').filter(|w| w.ends_with(".png")).collect();
    assert!(figures.len() >= 8, "{listed}");
    for f in &figures {
        assert!(
            run.join("report").join(f).is_file(),
            "{f} is listed but missing"
        );
        let svg = f.replace(".png", ".svg");
        assert!(run.join("report").join(&svg).is_file(), "{svg} is missing");
        assert!(
            html.contains(&format!("src=\"{f}\"")),
            "{f} is not on index.html"
        );
    }
    for line in summary.lines().filter(|l| l.starts_with("Not drawn: `")) {
        let name = line.split('`').nth(1).unwrap();
        assert!(
            !run.join("report").join(format!("{name}.png")).exists(),
            "{line}"
        );
        assert!(
            html.contains(&format!("<b>{name}</b>: not drawn")),
            "{line}"
        );
    }
    assert!(
        !html.contains("http://") && !html.contains("https://"),
        "the page must not need the network"
    );

    let visit = visit(&page, &dir.path().join("shot.png"));
    assert!(visit.console.is_empty(), "console: {:#?}", visit.console);
    let (share, colours) = ink(&visit.screenshot);
    eprintln!(
        "screenshot: {:.1} % inked, {colours} colours",
        100.0 * share
    );
    assert!(share > 0.05 && colours > 200, "the screenshot looks blank");

    // `dexco report DIR` rebuilds the page from the run directory alone.
    std::fs::remove_file(&page).unwrap();
    let out = dexco_command().arg("report").arg(&run).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let again = std::fs::read_to_string(&page).unwrap();
    assert!(again.contains("media/rollout.mp4"));
    assert_eq!(missing_links(&page), Vec::<String>::new());
}

#[test]
fn the_page_check_catches_a_script_error_and_a_missing_figure() {
    let dir = tiny_run();
    let report = dir.path().join("run").join("report");
    std::fs::remove_file(report.join("stage3.png")).unwrap();
    let page = report.join("index.html");
    let html = std::fs::read_to_string(&page)
        .unwrap()
        .replace("</body>", "<script>no_such_function();</script></body>");
    std::fs::write(&page, html).unwrap();

    assert_eq!(missing_links(&page), vec!["stage3.png".to_string()]);
    let visit = visit(&page, &dir.path().join("shot.png"));
    let all = visit.console.join("\n");
    assert!(all.contains("Uncaught ReferenceError"), "console: {all}");
    assert!(all.contains("missing image: stage3.png"), "console: {all}");
}

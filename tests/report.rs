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

/// The browser the page tests open pages in: Chromium (Debian's package `chromium`) or Google Chrome installed as
/// a package, on PATH. Not a snap's: its private /tmp cannot open the test's pages. None on a machine without one:
/// the page tests then skip, saying what to install, except under CI (`CI` set), where they fail instead, so
/// that CI, which installs Chromium, never skips them.
fn browser() -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    for name in ["chromium", "chromium-browser", "google-chrome"] {
        for dir in std::env::split_paths(&path) {
            let p = dir.join(name);
            let real = p.canonicalize().unwrap_or(p.clone());
            if p.is_file() && !real.starts_with("/snap") && !dir.starts_with("/snap") {
                return Some(p);
            }
        }
    }
    None
}

/// The browser, or None after saying why the test skips (a failure under CI).
fn browser_or_skip(test: &str) -> Option<PathBuf> {
    let found = browser();
    if found.is_none() {
        let what = "no Chromium on PATH: install Debian's `chromium` package (sudo apt-get install chromium), or Google Chrome's .deb on Ubuntu, where Chromium is only a snap";
        let ci = std::env::var("CI").is_ok_and(|v| !v.is_empty() && v != "false");
        assert!(
            !ci,
            "{test}: {what} (CI installs it, so here it must be found)"
        );
        eprintln!("{test}: SKIPPED, {what}");
    }
    found
}

/// Opens `page` in headless Chromium from disk, as a reader would, and takes a screenshot. Chromium prints
/// each console message (script errors included, as `Uncaught …`) to stderr with `--enable-logging=stderr`.
fn visit(browser: &Path, page: &Path, shot: &Path) -> Visit {
    let profile = tempfile::tempdir().unwrap();
    let url = format!("file://{}", page.canonicalize().unwrap().display());
    let out = Command::new(browser)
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
    let Some(browser) = browser_or_skip("the_report_page_opens_in_chromium") else {
        return;
    };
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
        "Stage 3 as a test: paired differences on held-out pairs",
        "config.toml (resolved)",
    ] {
        assert!(html.contains(part), "index.html lacks {part}");
    }
    assert_eq!(missing_links(&page), Vec::<String>::new());
    // The clip draws the best hand beside the baseline and the paper's hand (one of them, if it is the best).
    let caption = std::fs::read_to_string(run.join("report/media/caption.txt")).unwrap();
    assert!(
        caption.contains("baseline") && caption.contains("paper's hand"),
        "{caption}"
    );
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

    let visit = visit(&browser, &page, &dir.path().join("shot.png"));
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
    let Some(browser) = browser_or_skip("the_page_check_catches_a_script_error") else {
        return;
    };
    let dir = tiny_run();
    let report = dir.path().join("run").join("report");
    std::fs::remove_file(report.join("stage3.png")).unwrap();
    let page = report.join("index.html");
    let html = std::fs::read_to_string(&page)
        .unwrap()
        .replace("</body>", "<script>no_such_function();</script></body>");
    std::fs::write(&page, html).unwrap();

    assert_eq!(missing_links(&page), vec!["stage3.png".to_string()]);
    let visit = visit(&browser, &page, &dir.path().join("shot.png"));
    let all = visit.console.join("\n");
    assert!(all.contains("Uncaught ReferenceError"), "console: {all}");
    assert!(all.contains("missing image: stage3.png"), "console: {all}");
}

/// A table's header cells and its number of body rows, as text (marks and tags removed).
type Table = (Vec<String>, usize);

fn plain(cell: &str) -> String {
    let mut out = String::new();
    let mut tag = false;
    for c in cell.chars() {
        match c {
            '<' => tag = true,
            '>' => tag = false,
            _ if !tag => out.push(c),
            _ => {}
        }
    }
    out.replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&amp;", "&")
        .replace("**", "")
        .replace('`', "")
        .trim()
        .to_string()
}

fn markdown_tables(md: &str) -> Vec<Table> {
    let mut out = Vec::new();
    let mut lines = md.lines().peekable();
    while let Some(line) = lines.next() {
        if !line.starts_with('|') {
            continue;
        }
        let header = dexco::report::html::table_cells(line)
            .iter()
            .map(|c| plain(c))
            .collect();
        let mut rows = 0;
        while let Some(next) = lines.next_if(|l| l.starts_with('|')) {
            if !next.contains("---") {
                rows += 1;
            }
        }
        out.push((header, rows));
    }
    out
}

fn html_tables(html: &str) -> Vec<Table> {
    html.split("<table>")
        .skip(1)
        .map(|t| {
            let t = t.split("</table>").next().unwrap_or("");
            let header = t
                .split("<th>")
                .skip(1)
                .map(|c| plain(c.split("</th>").next().unwrap_or("")))
                .collect();
            (header, t.matches("<tr>").count().saturating_sub(1))
        })
        .collect()
}

/// Every table of `summary.md`, with its header and rows, is on `index.html`; and every figure is drawn for its
/// stated print width (3.5 or 7 in at 144 px per inch) with no text below 7 pt there (14 px in the SVG).
#[test]
fn the_page_has_every_table_of_the_summary_and_every_figure_prints_at_7_pt() {
    let dir = tiny_run();
    let report = dir.path().join("run").join("report");
    let summary = std::fs::read_to_string(report.join("summary.md")).unwrap();
    let html = std::fs::read_to_string(report.join("index.html")).unwrap();
    let (md, page) = (markdown_tables(&summary), html_tables(&html));
    assert!(md.len() >= 6, "summary.md has {} tables", md.len());
    for t in &md {
        assert!(
            page.contains(t),
            "index.html lacks summary.md's table {:?} ({} rows); it has {page:?}",
            t.0,
            t.1
        );
    }
    for (name, width) in dexco::report::PRINT_WIDTH {
        let svg = match std::fs::read_to_string(report.join(format!("{name}.svg"))) {
            Ok(s) => s,
            Err(_) => continue,
        };
        let attr = |key: &str, text: &str| -> Vec<f64> {
            text.split(&format!("{key}=\""))
                .skip(1)
                .filter_map(|v| v.split('"').next()?.parse().ok())
                .collect()
        };
        let head = svg.split('>').next().unwrap();
        assert_eq!(attr("width", head), vec![width as f64], "{name}: {head}");
        assert!(
            html.contains(&format!(
                "Drawn for a print width of {} in.",
                width as f64 / 144.0
            )),
            "{name}"
        );
        let sizes = attr("font-size", &svg);
        assert!(!sizes.is_empty(), "{name} has no text");
        let smallest = sizes.iter().copied().fold(f64::INFINITY, f64::min);
        // 7 pt at 144 px per inch: 14 px.
        assert!(
            smallest >= 14.0,
            "{name}: a text of {smallest:.1} px is {:.1} pt at {} in",
            smallest / 2.0,
            width as f64 / 144.0
        );
    }
}

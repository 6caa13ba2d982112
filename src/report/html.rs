//! `report/index.html`: the whole run on one page that opens from disk (no server, no network, no script
//! from elsewhere): the conclusion, the rendered strips and video of the best and baseline hands, every section
//! and table of `summary.md` (stage 1, the race, best against baseline, stage 3 per hand, importance, the
//! verdict, DIAL-MPC against MPPI), every figure with its print width, the config, links to the best design.

use super::ReportError;
use crate::run::RunRecord;
use crate::store::EvalStatus;
use std::fmt::Write as _;

/// The figures the report draws, in the page's order, with the question each answers.
pub const FIGURES: [(&str, &str); 9] = [
    (
        "stage1",
        "Stage 1: does a parameter alone matter? Its search on the search pairs, and its pick re-run with the baseline on fresh confirmation pairs against the activity threshold that decided.",
    ),
    (
        "convergence",
        "Stage 2: did the joint search over the active parameters find better designs as it went? Each evaluation and the best so far, against the baseline on the same pairs.",
    ),
    (
        "damping_friction",
        "The paper's Fig. 1: how do joint damping and fingertip friction act together? One cell per grid point.",
    ),
    (
        "tip_damping",
        "The paper's Fig. 2: fingertip length scale against the fingertip contact time constant, every design that varied them, coloured by score.",
    ),
    (
        "fingertips",
        "The paper's Fig. 4: does each fingertip's length matter on its own? One sweep per finger, against the baseline at 1.",
    ),
    (
        "importance",
        "Which parameters does the stage-2 surrogate say matter (Sobol' indices, length-scales), beside stage 1's confirmed improvements? The method is written on the figure.",
    ),
    (
        "friction_objects",
        "The paper's friction study: does higher fingertip friction help on every object and shape? The objective per object, with each slope's interval.",
    ),
    (
        "stage3",
        "Stage 3, the verdict: each hand against the baseline on every held-out pair, with the mean and its 95 % interval (cluster bootstrap-t, by object).",
    ),
    (
        "stage3_hands",
        "Stage 3 per hand: each hand's mean return and rotation on the held-out pairs under each controller.",
    ),
];

/// Marks a picture or video that did not load, on the page and in the browser's console: a report copied
/// without its files says so instead of showing empty frames.
const CHECK: &str = "<script>\nwindow.addEventListener('load', function () {\n  document.querySelectorAll('img').forEach(function (img) {\n    if (!img.complete || img.naturalWidth === 0) {\n      console.error('missing image: ' + img.getAttribute('src'));\n      img.insertAdjacentHTML('afterend', '<p class=\"note\">missing: ' + img.getAttribute('src') + '</p>');\n    }\n  });\n  document.querySelectorAll('video').forEach(function (v) {\n    if (v.error) { console.error('video failed: ' + v.getAttribute('src')); }\n  });\n});\n</script>\n";

/// Markdown's inline marks as HTML: `**bold**` and `` `code` ``, the rest escaped.
fn inline(text: &str) -> String {
    let mut out = String::new();
    let (mut bold, mut code) = (false, false);
    let mut rest = text;
    while !rest.is_empty() {
        if !code && rest.starts_with("**") {
            out.push_str(if bold { "</b>" } else { "<b>" });
            bold = !bold;
            rest = &rest[2..];
        } else if rest.starts_with('`') {
            out.push_str(if code { "</code>" } else { "<code>" });
            code = !code;
            rest = &rest[1..];
        } else {
            let c = rest.chars().next().unwrap_or(' ');
            out.push_str(&esc(&c.to_string()));
            rest = &rest[c.len_utf8()..];
        }
    }
    if code {
        out.push_str("</code>");
    }
    if bold {
        out.push_str("</b>");
    }
    out
}

/// The cells of a Markdown table row (`| a | b |`).
pub fn table_cells(line: &str) -> Vec<String> {
    let t = line.trim();
    let t = t.strip_prefix('|').unwrap_or(t);
    let t = t.strip_suffix('|').unwrap_or(t);
    t.split('|').map(|c| c.trim().to_string()).collect()
}

/// The subset of Markdown `summary.md` is written in, as HTML: `##` headings, paragraphs, tables (the first row
/// the header, the `---` row dropped), bold and code marks.
pub fn markdown_to_html(md: &str) -> String {
    let mut out = String::new();
    let mut para: Vec<&str> = Vec::new();
    let flush = |para: &mut Vec<&str>, out: &mut String| {
        if !para.is_empty() {
            let _ = writeln!(out, "<p>{}</p>", inline(&para.join(" ")));
            para.clear();
        }
    };
    let mut lines = md.lines().peekable();
    while let Some(line) = lines.next() {
        if let Some(title) = line.strip_prefix("## ") {
            flush(&mut para, &mut out);
            let _ = writeln!(out, "<h2>{}</h2>", inline(title));
        } else if line.starts_with("# ") {
            flush(&mut para, &mut out);
        } else if line.starts_with('|') {
            flush(&mut para, &mut out);
            let mut rows = vec![line];
            while let Some(next) = lines.next_if(|l| l.starts_with('|')) {
                rows.push(next);
            }
            out.push_str("<table>\n");
            for (k, row) in rows.iter().enumerate() {
                let cells = table_cells(row);
                if k == 1
                    && cells
                        .iter()
                        .all(|c| !c.is_empty() && c.chars().all(|x| x == '-' || x == ':'))
                {
                    continue;
                }
                let tag = if k == 0 { "th" } else { "td" };
                let _ = writeln!(
                    out,
                    "<tr>{}</tr>",
                    cells
                        .iter()
                        .map(|c| format!("<{tag}>{}</{tag}>", inline(c)))
                        .collect::<String>()
                );
            }
            out.push_str("</table>\n");
        } else if line.trim().is_empty() {
            flush(&mut para, &mut out);
        } else {
            para.push(line);
        }
    }
    flush(&mut para, &mut out);
    out
}

/// Escapes text for HTML.
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

const STYLE: &str = "body{font-family:sans-serif;max-width:1300px;margin:2em auto;padding:0 1em;color:#222}\
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #bbb;padding:.25em .6em;text-align:right}\
th{background:#eee}td:first-child,th:first-child{text-align:left}img{max-width:100%;border:1px solid #ddd}\
figure{margin:1.5em 0}figcaption{color:#444;font-size:.95em}pre{background:#f6f6f6;padding:.8em;overflow:auto}\
.note{color:#8a4b00}video{max-width:100%}";

/// Writes `report/index.html` in the run's directory from the run and the files beside it.
pub fn write(record: &RunRecord) -> Result<(), ReportError> {
    let cfg = record.config();
    let out = record.dir().join("report");
    std::fs::create_dir_all(&out)?;
    let results = record.stage1();
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <title>dexco codesign run ({preset})</title><style>{STYLE}</style></head><body>\n\
         <h1>dexco codesign run <small>({preset} preset)</small></h1>\n",
        preset = esc(&cfg.preset)
    );
    let provenance = record.provenance();
    let _ = writeln!(
        h,
        "<p class=\"{}\">{}</p>",
        if provenance.is_stale() {
            "note"
        } else {
            "provenance"
        },
        esc(&provenance.line())
    );
    if let Some(c) = super::conclusion(record.stage3()) {
        let _ = writeln!(h, "<p><b>{}</b></p>", esc(&c));
    }
    let all = record.rows().all();
    let count = |s: EvalStatus| all.iter().filter(|r| r.status == s).count();
    let mut links = Vec::new();
    for (file, what) in [
        ("../best_design.toml", "best_design.toml"),
        (
            "../best_scene.xml",
            "best_scene.xml (MJCF, keyframe <code>home</code>)",
        ),
        ("summary.md", "summary.md"),
    ] {
        if out.join(file).is_file() {
            links.push(format!("<a href=\"{file}\">{what}</a>"));
        }
    }
    let _ = writeln!(
        h,
        "<p>{} evaluations ({} ok, {} failed, {} diverged), {:.0} s of evaluation time in all. \
         The best hand and the text summary: {}.</p>",
        all.len(),
        count(EvalStatus::Ok),
        count(EvalStatus::Failed),
        count(EvalStatus::Diverged),
        all.iter().filter_map(|r| r.wall_s).sum::<f64>(),
        if links.is_empty() {
            "not written".to_string()
        } else {
            links.join(", ")
        }
    );

    // Rendered episodes first: what the hands do.
    let media = out.join("media");
    h.push_str("<h2>The best hand and the baseline, rendered</h2>\n");
    if media.join("strip.png").is_file() && media.join("rollout.mp4").is_file() {
        let caption = std::fs::read_to_string(media.join("caption.txt")).unwrap_or_default();
        let _ = writeln!(
            h,
            "<p>{}</p>\n<figure><img src=\"media/strip.png\" alt=\"frame strip of the best and baseline hands\">\
             <figcaption>Six frames at even times (the paper's Fig. 3); top row first in the video's order.</figcaption></figure>\n\
             <video src=\"media/rollout.mp4\" controls muted loop preload=\"metadata\" width=\"1280\"></video>\n\
             <p><a href=\"media/rollout.mp4\">rollout.mp4</a> (H.264, 50 fps, real time) · \
             <a href=\"media/episode.json\">episode.json</a> (the episodes' metrics)</p>",
            esc(caption.trim())
        );
    } else {
        let why = std::fs::read_to_string(media.join("missing.txt"))
            .unwrap_or_else(|_| "not rendered yet (run `dexco codesign` to the end)".into());
        let _ = writeln!(
            h,
            "<p class=\"note\">No rendered episode: {}</p>",
            esc(why.trim())
        );
    }

    // The summary's sections, stage 1 to DIAL-MPC against MPPI, with every table of `summary.md`: taken from
    // it, so that the page and the text cannot differ.
    match std::fs::read_to_string(out.join("summary.md")) {
        Ok(md) => {
            let from = md.find("\n## ").map_or(md.len(), |i| i + 1);
            h.push_str(&markdown_to_html(&md[from..]));
        }
        Err(_) => h.push_str(
            "<p class=\"note\">No summary.md yet: its tables appear here once `dexco report` has written it.</p>\n",
        ),
    }
    let active: Vec<&str> = results
        .iter()
        .filter(|r| r.active)
        .map(|r| r.param.as_str())
        .collect();
    let _ = writeln!(
        h,
        "<p>Active parameters (searched jointly in stage 2): <b>{}</b></p>",
        if active.is_empty() {
            "none passed the rule above (improvement ≥ δ·|baseline|, interval above zero and Holm-adjusted p < 0.05); stage 2 searched the two that improved most".to_string()
        } else {
            esc(&active.join(", "))
        }
    );

    // Figures.
    h.push_str("<h2>Figures</h2>\n");
    let omitted = super::left_out(record);
    for (name, caption) in FIGURES {
        if let Some((_, why)) = omitted.iter().find(|(n, _)| *n == name) {
            let _ = writeln!(
                h,
                "<p class=\"note\" id=\"{name}\"><b>{name}</b>: not drawn, {}.</p>",
                esc(why)
            );
            continue;
        }
        if !out.join(format!("{name}.png")).is_file() {
            continue;
        }
        let svg = if out.join(format!("{name}.svg")).is_file() {
            format!(" (<a href=\"{name}.svg\">SVG</a>)")
        } else {
            String::new()
        };
        let _ = writeln!(
            h,
            "<figure id=\"{name}\"><img src=\"{name}.png\" alt=\"{name}\"><figcaption><b>{name}</b>: {} Drawn for a print width of {} in.{svg}</figcaption></figure>",
            esc(caption),
            super::print_inches(name)
        );
    }

    let _ = writeln!(
        h,
        "<h2>Config</h2>\n<details><summary>config.toml (resolved)</summary><pre>{}</pre></details>\n{CHECK}</body></html>",
        esc(record.config_text())
    );
    Ok(std::fs::write(out.join("index.html"), h)?)
}

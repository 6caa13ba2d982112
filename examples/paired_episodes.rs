//! Two hands' `dexco evaluate --out` files paired by (object, seed): A − B in the rotation score (a dropped
//! episode counts only its negative rotation, as codesign scores it), in return and in rotation with drops not
//! penalised, judged as stage 3 judges: the object the unit drawn (cluster bootstrap-t 95 % interval, signed-rank
//! test on the objects' mean differences), one comparison's p (no Holm across the three).
//!
//! `cargo run --release --example paired_episodes -- A1.json A2.json … -- B1.json B2.json …`
//!
//! For a comparison that a codesign run's stage 3 did not make, e.g. a design the race did not choose against
//! the paper's hand on the run's held-out pairs (the files of `evaluate --objects heldout10 --seed S` per seed).

use dexco::evaluation::rotation_score;
use dexco::metrics::EpisodeResult;
use dexco::stats::paired_difference_clustered;
use std::collections::BTreeMap;

/// A metric of one episode, with its name.
type Metric = (&'static str, fn(&EpisodeResult) -> f64);

/// The episodes of `evaluate --out` files, keyed by (object, seed).
fn episodes(files: &[String]) -> BTreeMap<(String, u64), EpisodeResult> {
    let mut out = BTreeMap::new();
    for f in files {
        let text = std::fs::read_to_string(f).unwrap_or_else(|e| panic!("{f}: {e}"));
        let doc: serde_json::Value =
            serde_json::from_str(&text).unwrap_or_else(|e| panic!("{f}: {e}"));
        let list: Vec<EpisodeResult> = serde_json::from_value(doc["episodes"].clone())
            .unwrap_or_else(|e| panic!("{f}: its episodes: {e}"));
        for e in list {
            out.insert((e.object.clone(), e.seed), e);
        }
    }
    out
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(split) = args.iter().position(|a| a == "--") else {
        eprintln!("usage: paired_episodes A.json … -- B.json …");
        std::process::exit(2);
    };
    let (a, b) = (episodes(&args[..split]), episodes(&args[split + 1..]));
    let pairs: Vec<(&EpisodeResult, &EpisodeResult)> = a
        .iter()
        .filter_map(|(k, ea)| b.get(k).map(|eb| (ea, eb)))
        .collect();
    // Each object a cluster, numbered in name order.
    let names: Vec<&String> = pairs.iter().map(|(ea, _)| &ea.object).collect();
    let mut objects: Vec<&String> = names.clone();
    objects.sort();
    objects.dedup();
    let clusters: Vec<usize> = names
        .iter()
        .map(|n| objects.binary_search(n).unwrap_or_default())
        .collect();
    println!(
        "{} pairs in common, on {} objects",
        pairs.len(),
        objects.len()
    );
    let metrics: [Metric; 3] = [
        ("rotation (rad)", rotation_score),
        ("return", |e| e.return_),
        ("rotation, drops not penalised (rad)", |e| e.rotation_z_rad),
    ];
    for (k, (name, metric)) in metrics.iter().enumerate() {
        let xa: Vec<f64> = pairs.iter().map(|(ea, _)| metric(ea)).collect();
        let xb: Vec<f64> = pairs.iter().map(|(_, eb)| metric(eb)).collect();
        let d = paired_difference_clustered(&xa, &xb, &clusters, 17 + k as u64);
        println!(
            "A − B, {name}: {:+.3} (95% CI by object {:+.3} … {:+.3}, signed-rank p on object means {:.3}, {}/{} pairs won): {}",
            d.mean,
            d.ci_lo,
            d.ci_hi,
            d.p,
            d.wins,
            d.n,
            d.verdict.text()
        );
    }
}

//! The design space's corners: every parameter at its lower and upper bound alone, and 64
//! seeded random combinations of extremes (every parameter, geometry included, at one end or the other). Each
//! scene builds, settles, and runs 20 control steps of MPPI, ending `ok`, `diverged` or `failed` — never a panic,
//! a process exit or a hang. A sample runs in the suite; all 126 designs:
//! `cargo test --release --test corners -- --ignored --nocapture` (prints the table of statuses).

use dexco::design::{Design, Param};
use dexco::evaluation::{Job, Unobserved};
use dexco::metrics::Status;
use dexco::run::Objective;
use dexco::scene::ObjectSpec;
use dexco::settings::{ControllerKind, Settings};
use rand::{Rng, SeedableRng};

/// (label, design) for every corner: each parameter alone at each bound, then the 64 random combinations.
fn corners() -> Vec<(String, Design)> {
    let base = Design::baseline();
    let mut out = Vec::new();
    for p in Param::all() {
        let i = p.info();
        for (end, v) in [("lo", i.lo), ("hi", i.hi)] {
            out.push((format!("{p}={v} ({end})"), base.with(p, v).unwrap()));
        }
    }
    // Per-finger lengths rather than `tip_length_scale` (which would overwrite them), so each finger varies.
    let params: Vec<Param> = Param::all()
        .into_iter()
        .filter(|p| *p != Param::TipLengthScaleAll)
        .collect();
    for seed in 0..64u64 {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1400 + seed);
        let mut d = base.clone();
        let mut highs = Vec::new();
        for &p in &params {
            let i = p.info();
            let hi = rng.random_bool(0.5);
            d.set(p, if hi { i.hi } else { i.lo }).unwrap();
            if hi {
                highs.push(p.name());
            }
        }
        out.push((format!("combo {seed} (high: {})", highs.join(" ")), d));
    }
    out
}

fn settings() -> Settings {
    let mut s = Settings::default();
    for kv in [
        "mppi.samples=8",
        "mppi.horizon=10",
        "episode.steps=20",
        "threads=2",
    ] {
        s.set(kv).unwrap();
    }
    s
}

/// Runs the corners at `indices`; returns (label, status, error) rows.
fn sweep(indices: impl Iterator<Item = usize>) -> Vec<(String, Status, String)> {
    let all = corners();
    let settings = settings();
    let mut rows = Vec::new();
    let hand = dexco::hands::HandSpec::allegro();
    for k in indices {
        let (label, design) = &all[k];
        let r = Job {
            hand: &hand,
            design,
            objects: &[ObjectSpec::cube().name],
            seeds: &[0],
            controller: ControllerKind::Mppi,
            settings: &settings,
            objective: Objective::default(),
        }
        .run(&mut Unobserved)
        .episodes
        .remove(0);
        let steps_ok = r.status != Status::Ok || r.steps == 20 || r.dropped;
        assert!(steps_ok, "{label}: ok after {} of 20 steps", r.steps);
        if r.status != Status::Ok {
            assert!(
                r.error.is_some(),
                "{label}: {:?} without a reason",
                r.status
            );
        }
        rows.push((
            label.clone(),
            r.status,
            r.error.unwrap_or_else(|| {
                if r.dropped {
                    "dropped".into()
                } else {
                    String::new()
                }
            }),
        ));
    }
    rows
}

fn print(rows: &[(String, Status, String)]) {
    for (label, status, why) in rows {
        eprintln!("| {label} | {status:?} | {why} |");
    }
    let count = |s: Status| rows.iter().filter(|r| r.1 == s).count();
    eprintln!(
        "{} designs: ok {}, diverged {}, failed {}",
        rows.len(),
        count(Status::Ok),
        count(Status::Diverged),
        count(Status::Failed)
    );
}

/// The one parameter whose bound alone makes a hand the scene check refuses: under-damped fingertip contacts
/// (damping ratio 0.1) bounce the cube off the palm while it settles (docs/corners.md).
const REFUSED_ALONE: &str = "tip_solref_dampratio=0.1 (lo)";

#[test]
fn a_sample_of_the_corners_runs_to_a_status() {
    // Every 8th corner: alone-bound cases of every kind of parameter and eight random combinations. `sweep`
    // checks each one's status and reason.
    let rows = sweep((0..corners().len()).step_by(8));
    print(&rows);
    // Any one parameter at either bound, the others at the baseline, is a hand MPPI runs: the search box is
    // usable edge to edge, one parameter at a time (stage 1's searches rely on it).
    for (label, status, why) in &rows {
        if !label.starts_with("combo") && label != REFUSED_ALONE {
            assert_eq!(*status, Status::Ok, "{label}: {why}");
        }
    }
}

#[test]
#[ignore]
fn every_corner_runs_to_a_status() {
    let rows = sweep(0..corners().len());
    print(&rows);
}

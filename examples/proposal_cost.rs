//! The coordinator's cost per proposal: [`dexco::bayesopt::propose`] with `n` stored evaluations and 100 in flight
//! (fit the noise-aware GP, believe the pending points, maximise EI) — what `run_search` does per step with
//! `--in-flight`. Synthetic 4-D data (a smooth bump plus noise, standard error 0.1 per score), the same data for
//! every repeat of a size; each repeat proposes with another seed. Prints, per size, the median wall and CPU
//! seconds of a cold proposal (hyper-parameters searched), of its GP fit alone, and of a proposal by a
//! [`dexco::bayesopt::Proposer`] that kept its hyper-parameters from a proposal before (what `--in-flight` does
//! between hyper-parameter searches). CPU time is this process's (all threads), so it stays meaningful on a
//! shared machine where wall time does not.
//!
//! `cargo run --release --example proposal_cost -- 100 1000 10000` (sizes; default 100 1000 10000; `--repeats R`,
//! default 3).
//!
//! `… -- --models 100 200 1000 10000`: instead, the cost of one GP fit by the models considered for large data,
//! on the same data: the exact GP on all points (sizes up to `search::EXACT_MAX`), the exact GP on the bounded
//! subset (above), and egobox-gp's sparse GP (FITC, 100 inducing points picked at random from the data, its
//! noise variance estimated) — the reason `src/search.rs` bounds the data rather than going sparse.

use rand::{Rng, SeedableRng};
use std::time::Instant;

/// CPU seconds this process has used (user + system, all threads), from /proc/self/stat.
fn cpu_s() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let fields: Vec<&str> = stat
        .rsplit_once(')')
        .map(|(_, rest)| rest.split_whitespace().collect())
        .unwrap_or_default();
    let tick = |i: usize| {
        fields
            .get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    // utime and stime are fields 14 and 15 of the file, 12 and 13 after the command name; in clock ticks (100/s
    // on Linux).
    (tick(11) + tick(12)) / 100.0
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// `n` synthetic stored evaluations in `dim` dimensions (coordinates, scores, standard errors) and 100 points
/// in flight.
#[allow(clippy::type_complexity)]
fn data(n: usize, dim: usize) -> (Vec<Vec<f64>>, Vec<f64>, Vec<f64>, Vec<Vec<f64>>) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(n as u64);
    let mut point = || {
        (0..dim)
            .map(|_| rng.random_range(0.0..1.0))
            .collect::<Vec<f64>>()
    };
    let xs: Vec<Vec<f64>> = (0..n).map(|_| point()).collect();
    let pending: Vec<Vec<f64>> = (0..100).map(|_| point()).collect();
    let mut noise = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let ys: Vec<f64> = xs
        .iter()
        .map(|x| {
            -x.iter().map(|v| (v - 0.6).powi(2)).sum::<f64>() * 5.0 + noise.random_range(-0.2..0.2)
        })
        .collect();
    (xs, ys, vec![0.1; n], pending)
}

/// One fit per model and size: wall and CPU seconds.
fn models(sizes: &[usize]) {
    use egobox_gp::{Inducings, SparseKriging};
    use linfa::prelude::{Dataset, Fit};
    println!("| points | model | fit wall s | fit CPU s |");
    println!("|---:|---|---:|---:|");
    for &n in sizes {
        let (xs, ys, ses, _) = data(n, 4);
        let (w0, c0) = (Instant::now(), cpu_s());
        let m = dexco::bayesopt::Surrogate::fit(&xs, &ys, &ses);
        let what = match m.as_ref().and_then(|m| m.fitted_on.as_ref()) {
            Some(keep) => format!("exact GP on the subset of {}", keep.len()),
            None => "exact GP on all".to_string(),
        };
        println!(
            "| {n} | {what} | {:.2} | {:.2} |",
            w0.elapsed().as_secs_f64(),
            cpu_s() - c0
        );
        let x = ndarray::Array2::from_shape_fn((n, 4), |(i, j)| xs[i][j]);
        let data = Dataset::new(x, ndarray::Array1::from(ys.clone()));
        let (w0, c0) = (Instant::now(), cpu_s());
        let sparse = SparseKriging::<f64>::params(Inducings::Randomized(100))
            .seed(Some(1))
            .fit(&data);
        println!(
            "| {n} | sparse GP (FITC, 100 inducing){} | {:.2} | {:.2} |",
            if sparse.is_ok() { "" } else { ", failed" },
            w0.elapsed().as_secs_f64(),
            cpu_s() - c0
        );
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let repeats = args
        .iter()
        .position(|a| a == "--repeats")
        .and_then(|i| args.get(i + 1))
        .and_then(|r| r.parse().ok())
        .unwrap_or(3usize);
    let sizes: Vec<usize> = args
        .iter()
        .enumerate()
        .filter(|(i, _)| *i == 0 || args[i - 1] != "--repeats")
        .filter_map(|(_, a)| a.parse().ok())
        .collect();
    let sizes = if sizes.is_empty() {
        vec![100, 1000, 10000]
    } else {
        sizes
    };
    if args.iter().any(|a| a == "--models") {
        models(&sizes);
        return;
    }
    let dim = 4;
    let pending_n = 100;
    println!(
        "| stored | in flight | GP points | cold proposal wall s | cold CPU s | of which GP fit CPU s | kept hyper-parameters wall s | kept CPU s |"
    );
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|");
    for n in sizes {
        let (xs, ys, ses, pending) = data(n, dim);
        let draw = |seed| dexco::bayesopt::Draw::new(dim, 2, seed);
        let (mut wall, mut cpu, mut fit_cpu) = (vec![], vec![], vec![]);
        let (mut warm_wall, mut warm_cpu) = (vec![], vec![]);
        let mut points = 0;
        for rep in 0..repeats {
            let c0 = cpu_s();
            let model = dexco::bayesopt::Surrogate::fit(&xs, &ys, &ses);
            fit_cpu.push(cpu_s() - c0);
            points = model
                .as_ref()
                .map(|m| m.fitted_on.as_ref().map_or(n, Vec::len))
                .unwrap_or(0);
            let (w0, c0) = (Instant::now(), cpu_s());
            let (x, how) = dexco::bayesopt::propose(&xs, &ys, &ses, &pending, draw(1 + rep as u64));
            wall.push(w0.elapsed().as_secs_f64());
            cpu.push(cpu_s() - c0);
            let proposer = dexco::bayesopt::Proposer::default();
            let seed = 100 + rep as u64;
            let _ = proposer.propose(&xs, &ys, &ses, &pending, draw(seed));
            let (w0, c0) = (Instant::now(), cpu_s());
            let (warm, _) = proposer.propose(&xs, &ys, &ses, &pending, draw(seed + 1));
            warm_wall.push(w0.elapsed().as_secs_f64());
            warm_cpu.push(cpu_s() - c0);
            eprintln!(
                "n = {n}, repeat {rep}: {how:?}, cold proposal {:.2} s wall / {:.2} s CPU -> {x:.3?}; kept hyper-parameters {:.3} s wall / {:.3} s CPU -> {warm:.3?}",
                wall[rep], cpu[rep], warm_wall[rep], warm_cpu[rep]
            );
        }
        println!(
            "| {n} | {pending_n} | {points} (+{pending_n} believed) | {:.2} | {:.2} | {:.2} | {:.3} | {:.3} |",
            median(&mut wall),
            median(&mut cpu),
            median(&mut fit_cpu),
            median(&mut warm_wall),
            median(&mut warm_cpu)
        );
    }
}

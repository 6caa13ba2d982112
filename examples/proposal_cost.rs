//! The coordinator's cost per proposal: fit the noise-aware GP to `n` stored evaluations, add 100 in flight as
//! kriging believers (a second fit and a prediction), and maximise EI — what `run_search` does per step with
//! `--in-flight`. Synthetic 4-D data (a smooth bump plus noise, standard error 0.1 per score).
//!
//! `cargo run --release --example proposal_cost -- 250 500 1000` (sizes; default 250 500 1000).

use rand::{Rng, SeedableRng};
use std::time::Instant;

fn main() {
    let sizes: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let sizes = if sizes.is_empty() {
        vec![250, 500, 1000]
    } else {
        sizes
    };
    let dim = 4;
    let pending_n = 100;
    for n in sizes {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(n as u64);
        let mut point = || {
            (0..dim)
                .map(|_| rng.random_range(0.0..1.0))
                .collect::<Vec<f64>>()
        };
        let xs: Vec<Vec<f64>> = (0..n).map(|_| point()).collect();
        let pending: Vec<Vec<f64>> = (0..pending_n).map(|_| point()).collect();
        let mut noise = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let ys: Vec<f64> = xs
            .iter()
            .map(|x| {
                -x.iter().map(|v| (v - 0.6).powi(2)).sum::<f64>() * 5.0
                    + noise.random_range(-0.2..0.2)
            })
            .collect();
        let ses = vec![0.1; n];
        let began = Instant::now();
        let (x2, y2, s2, how) = dexco::search::with_pending(&xs, &ys, &ses, &pending);
        let believe = began.elapsed().as_secs_f64();
        let x = dexco::search::suggest(dim, &x2, &y2, &s2, 2, 1);
        let total = began.elapsed().as_secs_f64();
        println!(
            "n = {n} stored, {pending_n} in flight ({how:?}): proposal {total:.2} s (pending points {believe:.2} s, fit + EI {:.2} s) -> {x:.3?}",
            total - believe
        );
    }
}

//! A tiny co-design run for the tests that run `dexco codesign` end to end: every stage, a few seconds of
//! work. The tests differ only in the knobs of [`Tiny`]; what the stages share (three samples per search, a
//! 2 × 2 grid, one held-out pair, small MPPI and DIAL-MPC, races of one look at 2 confirmation pairs; the
//! fingertip sweep only where a test asks) is written once here. The race's level is 0.6: on two objects the
//! signed-rank test's p is at least 0.5, and a look where the test cannot pass is refused; the tests check
//! the pipeline's paths, not its verdicts.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// The knobs the tests set of a tiny codesign config.
pub struct Tiny<'a> {
    pub threads: usize,
    pub parallel_designs: usize,
    /// At least two: the races run on 2 pairs of these × two seeds.
    pub friction_objects: &'a [&'a str],
    /// Stage 1's parameters.
    pub params: &'a [&'a str],
    /// Episode length of the searches (control steps).
    pub steps: usize,
    /// Episode length of stage 3.
    pub stage3_steps: usize,
    /// Each finger's length values of the fingertip sweep (empty: none; the quick preset's would add 12
    /// evaluations to every test).
    pub fingertips: &'a [f64],
}

/// One stage-1 parameter and short episodes: the least run that reaches stage 3.
pub const LEAST: Tiny<'static> = Tiny {
    threads: 2,
    parallel_designs: 2,
    friction_objects: &["set10:0", "set10:1"],
    params: &["kp"],
    steps: 10,
    stage3_steps: 5,
    fingertips: &[],
};

/// A TOML list of strings.
fn list(items: &[&str]) -> String {
    let quoted: Vec<String> = items.iter().map(|s| format!("\"{s}\"")).collect();
    format!("[{}]", quoted.join(", "))
}

impl Tiny<'_> {
    /// The config file's text (merged over the quick preset by `dexco codesign --config`). It keeps an
    /// older default's reward (centre weight 100 and ω_target 0.5 rad/s, now 10⁵ and 0.7): the tests
    /// count the rows of a run whose stage 1 finds all its parameters active, which on 0.6 s episodes rests on
    /// that reward; the pipeline's paths, not the evaluator's verdicts, are what they check.
    pub fn toml(&self) -> String {
        let mppi = "mppi = { samples = 6, horizon = 8, knots = 3 }";
        let search = format!(
            "samples = 3\nrandom_starts = 2\nsteps = {}\n{mppi}",
            self.steps
        );
        format!(
            "threads = {}\nparallel_designs = {}\nfriction_objects = {}\n\
             [stage1]\nparams = {}\n{search}\n[stage2]\n{search}\n[grid]\npoints = 2\n\
             [fingertips]\nvalues = {:?}\n\
             [confirm]\nseeds = [500, 501]\nrace = {{ looks = [2], min_accept = 2, alpha = 0.6 }}\n\
             [stage3]\nobjects = [\"heldout10:0\"]\nseeds = [1000]\nsteps = {}\n\
             dial = {{ samples = 8, iterations_init = 2 }}\n{mppi}\n\
             [reward]\nw_center = 100.0\nomega_target = [0.0, 0.0, 0.5]\n",
            self.threads,
            self.parallel_designs,
            list(self.friction_objects),
            list(self.params),
            self.fingertips,
            self.stage3_steps,
        )
    }
}

impl Tiny<'_> {
    /// Writes this config to `dir/tiny.toml` and runs `dexco codesign` on it to the end in `dir/run`; panics
    /// with its stderr when it fails. Returns the run directory and the command's stdout.
    pub fn run_in(&self, dir: &Path) -> (PathBuf, String) {
        run_config_in(&self.toml(), &dir.join("tiny.toml"), &dir.join("run"))
    }
}

/// Writes `toml` to `config` and runs `dexco codesign` on it to the end in `run`; panics with its output when it
/// fails. Returns the run directory and the command's stdout.
pub fn run_config_in(toml: &str, config: &Path, run: &Path) -> (PathBuf, String) {
    std::fs::write(config, toml).unwrap();
    (run.to_path_buf(), codesign_to_end(config, run))
}

/// Runs `dexco codesign --config CONFIG --out RUN` to the end; panics with its output when it fails. Returns its
/// stdout.
pub fn codesign_to_end(config: &Path, run: &Path) -> String {
    let out = super::dexco_command()
        .args(["codesign", "--config"])
        .arg(config)
        .arg("--out")
        .arg(run)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "codesign failed: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into()
}

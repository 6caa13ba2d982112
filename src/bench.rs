//! `dexco bench`: physics throughput of the rollout engine against a plain `mj_step` loop on the same scene and
//! the same control sequences, with one thread and with all threads; the planning model's (`plan.*`) physics
//! steps per second next to the plain loop's and its cost for the same rollouts; MPPI's (and with `--dial`
//! DIAL-MPC's) wall time per control step and per 10 s episode, planning on the world model and on the planning
//! model. Measurements alternate and repeat; medians are reported, and ratios are taken within one run.
//! [`info`] measures what a paired comparison learns per CPU-second (`dexco bench --info-per-cpu`); [`search`]
//! compares ways of searching the hand's shape at one budget (`dexco bench --search-strategies`).

pub mod info;
pub mod search;

/// A measurement's rows file as text, empty when it does not exist yet (a first run), so that a rerun resumes.
fn read_if_present(path: &std::path::Path) -> std::io::Result<String> {
    match std::fs::read_to_string(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(String::new()),
        other => other,
    }
}

use crate::control::Controller;
use crate::control::mppi::Mppi;
use crate::control::spline::Spline;
use crate::design::Design;
use crate::rollout::{PlanConfig, PlanModel, RolloutEngine};
use crate::scene::{ObjectSpec, Scene};
use crate::settings::Settings;
use crate::sim::Sim;
use crate::task::Task;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use std::time::Instant;

/// Candidate sequences like MPPI's: the home controls plus spline noise, clipped to the control range.
pub fn sample_sequences(scene: &Scene, settings: &Settings, count: usize, seed: u64) -> Vec<f64> {
    let m = &settings.mppi;
    let nu = scene.model.nu();
    let knots = if m.knots == 0 {
        m.horizon
    } else {
        m.knots.min(m.horizon)
    };
    let spline = Spline::new(knots, m.horizon, m.interpolation);
    let range = scene.model.actuator_ctrlrange().to_vec();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut out = vec![0.0; count * m.horizon * nu];
    for k in 0..count {
        let mut kn = scene.home.ctrl.repeat(knots);
        for (i, v) in kn.iter_mut().enumerate() {
            let a = i % nu;
            let z: f64 = StandardNormal.sample(&mut rng);
            *v += z * m.sigma * (range[2 * a + 1] - range[2 * a]);
        }
        let seq = &mut out[k * m.horizon * nu..(k + 1) * m.horizon * nu];
        spline.expand(&kn, nu, seq);
        for (i, v) in seq.iter_mut().enumerate() {
            let a = i % nu;
            *v = v.clamp(range[2 * a], range[2 * a + 1]);
        }
    }
    out
}

/// Plain loop on `model` (the scene's or a planning model): restore, set controls, step; nothing else. Returns
/// physics steps per second.
fn plain_loop(
    model: &crate::sim::Model,
    start: &[f64],
    seqs: &[f64],
    horizon: usize,
    threads: usize,
    substeps: usize,
) -> f64 {
    let nu = model.nu();
    let n = seqs.len() / (horizon * nu);
    let began = Instant::now();
    std::thread::scope(|s| {
        for w in 0..threads {
            s.spawn(move || {
                let mut sim = Sim::new(model);
                for k in (w..n).step_by(threads) {
                    sim.restore_state(start).expect("same model");
                    for t in 0..horizon {
                        let off = (k * horizon + t) * nu;
                        sim.ctrl_mut().copy_from_slice(&seqs[off..off + nu]);
                        sim.step_n(substeps);
                    }
                }
            });
        }
    });
    (n * horizon * substeps) as f64 / began.elapsed().as_secs_f64()
}

fn engine_rate(
    engine: &RolloutEngine,
    start: &[f64],
    u_prev: &[f64],
    seqs: &[f64],
    horizon: usize,
) -> f64 {
    let before = engine.physics_steps();
    let mut out = Vec::new();
    let began = Instant::now();
    engine.run(start, u_prev, seqs, horizon, &mut out);
    (engine.physics_steps() - before) as f64 / began.elapsed().as_secs_f64()
}

/// Median of a list.
pub fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Why the benchmark could not run: its scene or planning model could not be made.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error(transparent)]
    Scene(#[from] crate::scene::SceneError),
    #[error(transparent)]
    Sim(#[from] crate::sim::SimError),
    #[error(transparent)]
    Plan(#[from] crate::rollout::PlanError),
}

/// Model generation, compilation and in-place design edits: medians over `n` repetitions.
fn model_times(n: usize) -> Result<(), BenchError> {
    let design = Design::baseline();
    let object = ObjectSpec::cube();
    let scene = Scene::build(&design, &object)?;
    let mut edited = design.clone();
    edited.kp = 20.0;
    edited.tip_friction = 0.7;
    edited.mass_scale = 1.5;
    let (mut gen_compile, mut apply, mut build) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..n {
        let t = Instant::now();
        let xml =
            crate::scene::scene_xml(&crate::hands::HandSpec::allegro(), &design, &object, None);
        let m = crate::sim::Model::from_xml(&xml)?;
        gen_compile.push(t.elapsed().as_secs_f64());
        let mut m2 = m.duplicate();
        let t = Instant::now();
        crate::scene::apply_runtime(&mut m2, &scene.ids, &edited, &object);
        apply.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        Scene::build(&design, &object)?;
        build.push(t.elapsed().as_secs_f64());
    }
    println!(
        "model (median of {n}): generate + compile the MJCF {:.2} ms; apply runtime parameters in place {:.1} µs; \
         full scene build (compile, home posture, 2 s settle) {:.1} ms",
        median(&mut gen_compile) * 1e3,
        median(&mut apply) * 1e6,
        median(&mut build) * 1e3
    );
    Ok(())
}

/// Candidate sequences per measured batch: ≈ 0.5 s of physics on one core, long enough that a scheduler hiccup
/// on a shared machine is a small part of one measurement.
const BATCH: usize = 128;

/// Per-repeat physics rates (steps/s) of the plain loop and the engine, at 1 and at all threads.
#[derive(Default)]
struct Rates {
    plain1: Vec<f64>,
    engine1: Vec<f64>,
    plain_n: Vec<f64>,
    engine_n: Vec<f64>,
}

impl Rates {
    fn push(&mut self, p1: f64, e1: f64, pn: f64, en: f64) {
        self.plain1.push(p1);
        self.engine1.push(e1);
        self.plain_n.push(pn);
        self.engine_n.push(en);
    }

    /// Median and range of the per-repeat ratio a/b.
    fn ratio(a: &[f64], b: &[f64]) -> (f64, f64, f64) {
        let mut r: Vec<f64> = a.iter().zip(b).map(|(x, y)| x / y).collect();
        let med = median(&mut r); // sorts `r`, so its ends are the range
        (med, r[0], r[r.len() - 1])
    }

    /// Prints the table; returns the plain loop's median rate at all threads.
    fn print(&self, all: usize) -> f64 {
        let m = |v: &[f64]| median(&mut v.to_vec());
        println!(
            "{:<28} {:>14} {:>14} {:>26}",
            "physics steps/s (median)", "plain mj_step", "MPPI rollouts", "engine / plain (range)"
        );
        let pct = |(med, lo, hi): (f64, f64, f64)| {
            format!("{:.1}% ({:.1}–{:.1}%)", 100.0 * med, 100.0 * lo, 100.0 * hi)
        };
        println!(
            "{:<28} {:>14.0} {:>14.0} {:>26}",
            "1 thread",
            m(&self.plain1),
            m(&self.engine1),
            pct(Self::ratio(&self.engine1, &self.plain1))
        );
        println!(
            "{:<28} {:>14.0} {:>14.0} {:>26}",
            format!("{all} threads"),
            m(&self.plain_n),
            m(&self.engine_n),
            pct(Self::ratio(&self.engine_n, &self.plain_n))
        );
        let times = |(med, lo, hi): (f64, f64, f64)| format!("{med:.2}× ({lo:.2}–{hi:.2}×)");
        println!(
            "{:<28} {:>14} {:>14}",
            format!("{all} threads vs 1"),
            times(Self::ratio(&self.plain_n, &self.plain1)),
            times(Self::ratio(&self.engine_n, &self.engine1))
        );
        m(&self.plain_n)
    }
}

/// Runs the benchmark and prints its table.
pub fn run(settings: &Settings, repeats: usize, dial: bool) -> Result<(), BenchError> {
    model_times(50)?;
    let scene = Scene::build(&Design::baseline(), &ObjectSpec::cube())?;
    let task = Task::new(&scene, settings.reward.clone());
    let world = PlanModel::new(&scene.model, &PlanConfig::world())?;
    let plan = PlanModel::new(&scene.model, &settings.plan)?;
    let all = settings.threads.max(1);
    let h = settings.mppi.horizon;
    let seqs = sample_sequences(&scene, settings, BATCH, 7);
    let start = {
        let sim = scene.sim_at_home();
        let mut s = Vec::new();
        sim.save_state(&mut s);
        s
    };
    let sub = crate::rollout::DEFAULT_SUBSTEPS;
    let engine1 = RolloutEngine::new(&scene, &task, 1);
    let engine_n = RolloutEngine::new(&scene, &task, all);
    println!(
        "dexco bench: baseline hand + 5 cm cube, {BATCH} sequences × H={h} control steps × {sub} physics steps, {repeats} repeats, {all} threads"
    );
    // One repeat measures all four side by side; the order flips every repeat so that a drift in the machine's
    // speed does not favour either side. Ratios are taken within a repeat, then their median is reported: on a
    // shared machine a ratio of two adjacent measurements is far steadier than a ratio of two medians.
    let mut rates = Rates::default();
    for r in 0..repeats {
        let plain = |threads| plain_loop(&scene.model, &start, &seqs, h, threads, sub);
        let engine = |e: &RolloutEngine| engine_rate(e, &start, &scene.home.ctrl, &seqs, h);
        let (p1, e1, pn, en) = if r % 2 == 0 {
            let p1 = plain(1);
            let e1 = engine(&engine1);
            let pn = plain(all);
            (p1, e1, pn, engine(&engine_n))
        } else {
            let en = engine(&engine_n);
            let pn = plain(all);
            let e1 = engine(&engine1);
            (plain(1), e1, pn, en)
        };
        rates.push(p1, e1, pn, en);
    }
    let pn = rates.print(all);

    plan_rates(&scene, &world, &plan, &start, &seqs, h, all, repeats, pn);
    let plan_engine = RolloutEngine::with_plan(&scene, &plan, &task, all);
    let engines = [("world model", &engine_n), ("planning model", &plan_engine)];

    // Closed loop: MPPI control steps at the given settings, on each model in turn (order flipped every repeat).
    let steps = 10;
    let mut per_step = [Vec::new(), Vec::new()];
    for r in 0..repeats {
        for e in order(r) {
            let mut mppi = Mppi::new(settings.mppi.clone(), scene.model.nu());
            mppi.reset(&scene.home.ctrl, r as u64);
            per_step[e].push(closed_loop(&scene, engines[e].1, &mut mppi, steps) / steps as f64);
        }
    }
    let m = &settings.mppi;
    print_steps(
        &format!("MPPI K={} H={} N={}", m.samples, m.horizon, m.iterations),
        &engines,
        &mut per_step,
        0.0,
    );
    if dial {
        dial_steps(&scene, &settings.dial, &engines, repeats);
    }
    Ok(())
}

/// DIAL-MPC's wall time per control step at the `dial.*` settings, on both models, and beside it the reference
/// implementation's settings on the planning model, in the same repeats (order flipped every repeat): the ratio
/// of the two is taken within each repeat. Peak resident memory is reset before each setting's first step, so
/// each gets its own figure.
fn dial_steps(
    scene: &Scene,
    configured: &crate::control::dial::DialConfig,
    engines: &[(&str, &RolloutEngine); 2],
    repeats: usize,
) {
    use crate::control::dial::{Dial, DialConfig};
    // Every timed step runs Ndiffuse iterations (the first step's extra ones are added to the episode figure).
    let steady = |c: &DialConfig| DialConfig {
        iterations_init: c.iterations,
        ..c.clone()
    };
    let extra = |c: &DialConfig| {
        c.iterations_init.saturating_sub(c.iterations) as f64 / c.iterations.max(1) as f64
    };
    let (own, reference) = (steady(configured), steady(&DialConfig::reference()));
    let step = |c: &DialConfig, engine: &RolloutEngine, r: usize| {
        let mut dial = Dial::new(c.clone(), scene.model.nu());
        dial.reset(&scene.home.ctrl, r as u64);
        closed_loop(scene, engine, &mut dial, 1)
    };
    let mut per_step = [Vec::new(), Vec::new()];
    let mut ref_step = Vec::new();
    let (mut own_rss, mut ref_rss) = (0.0_f64, 0.0_f64);
    for r in 0..repeats {
        reset_peak_rss();
        for e in order(r) {
            per_step[e].push(step(&own, engines[e].1, r));
        }
        own_rss = own_rss.max(peak_rss_mb().unwrap_or(f64::NAN));
        reset_peak_rss();
        ref_step.push(step(&reference, engines[1].1, r));
        ref_rss = ref_rss.max(peak_rss_mb().unwrap_or(f64::NAN));
    }
    let name = |c: &DialConfig| {
        format!(
            "DIAL-MPC N={} σ={} Hsample={} Hnode={} Ndiffuse={}",
            c.samples, c.sigma, c.horizon, c.nodes, c.iterations
        )
    };
    let ratio = Rates::ratio(&per_step[1], &ref_step);
    print_steps(&name(&own), engines, &mut per_step, extra(configured));
    let t_ref = median(&mut ref_step.clone());
    println!(
        "{} (the reference's settings) on the planning model: {:.1} ms per control step (median of {}); a 10 s episode ≈ {:.0} s",
        name(&reference),
        t_ref * 1e3,
        ref_step.len(),
        t_ref * (500.0 + extra(&DialConfig::reference()))
    );
    println!(
        "DIAL-MPC at the dial.* settings / at the reference's, per control step on the planning model: {:.3}× ({:.3}–{:.3}×, per-repeat ratios)",
        ratio.0, ratio.1, ratio.2
    );
    println!(
        "peak resident memory: {own_rss:.0} MB at the dial.* settings, {ref_rss:.0} MB at the reference's"
    );
}

/// Resets this process's peak resident set size to its current size (Linux: `clear_refs` 5), so that the next
/// [`peak_rss_mb`] measures what came after. Where it cannot, the peak stays the process's.
fn reset_peak_rss() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

/// Which of the two models goes first in repeat `r`.
fn order(r: usize) -> [usize; 2] {
    if r.is_multiple_of(2) { [0, 1] } else { [1, 0] }
}

/// Runs `steps` closed-loop control steps from the home state (the world stepping at its own time step);
/// returns the wall time.
fn closed_loop(
    scene: &Scene,
    engine: &RolloutEngine,
    controller: &mut dyn Controller,
    steps: usize,
) -> f64 {
    let mut sim = scene.sim_at_home();
    let mut state = Vec::new();
    let mut u_prev = scene.home.ctrl.clone();
    let sub = crate::rollout::substeps_for(scene.model.timestep());
    let began = Instant::now();
    for _ in 0..steps {
        sim.save_state(&mut state);
        let u = controller.act(engine, &state, &u_prev);
        sim.ctrl_mut().copy_from_slice(&u);
        sim.step_n(sub);
        u_prev = u;
    }
    began.elapsed().as_secs_f64()
}

/// Prints a controller's wall time per control step on both models, their ratio (median of the per-repeat
/// ratios) and the wall time of a 10 s (500-step) episode; `extra_steps` is what the first step adds, in steps.
fn print_steps(
    name: &str,
    engines: &[(&str, &RolloutEngine); 2],
    per_step: &mut [Vec<f64>; 2],
    extra_steps: f64,
) {
    let ratio = Rates::ratio(&per_step[1], &per_step[0]);
    let steps = 500.0 + extra_steps;
    for (e, (label, engine)) in engines.iter().enumerate() {
        let t = median(&mut per_step[e]);
        println!(
            "{name} on the {label} ({} physics steps per control step): {:.1} ms per control step (median of {}); a 10 s episode ≈ {:.0} s",
            engine.substeps(),
            t * 1e3,
            per_step[e].len(),
            t * steps
        );
    }
    println!(
        "{name}: planning model / world model wall time per control step {:.2}× ({:.2}–{:.2}×, per-repeat ratios)",
        ratio.0, ratio.1, ratio.2
    );
}

/// The planning model against the world model in plain loops over the same sequences at all threads: physics
/// steps per second, and the wall time of the whole batch (the cost of the same rollouts).
#[allow(clippy::too_many_arguments)]
fn plan_rates(
    scene: &Scene,
    world: &PlanModel,
    plan: &PlanModel,
    start: &[f64],
    seqs: &[f64],
    h: usize,
    all: usize,
    repeats: usize,
    plain_rate: f64,
) {
    let (mut w, mut p, mut cost) = (Vec::new(), Vec::new(), Vec::new());
    for r in 0..repeats {
        let mut rate = [0.0; 2];
        for e in order(r) {
            let m = if e == 0 { world } else { plan };
            rate[e] = plain_loop(&m.model, start, seqs, h, all, m.substeps);
        }
        w.push(rate[0]);
        p.push(rate[1]);
        // Wall time of the batch ∝ physics steps / rate.
        cost.push((plan.substeps as f64 / rate[1]) / (world.substeps as f64 / rate[0]));
    }
    let c = &plan.config;
    let range = Rates::ratio(&cost, &vec![1.0; cost.len()]);
    println!(
        "planning model dt={} s ({} steps per control step), solver iterations {}, line search {}: plain loop {:.0} physics steps/s at {all} threads, next to the world model's {:.0} (dt {} s; {:.0} above); the same {} rollouts take {:.2}× the world model's wall time ({:.2}–{:.2}×)",
        c.dt,
        plan.substeps,
        c.iterations,
        c.ls_iterations,
        median(&mut p),
        median(&mut w),
        world.config.dt,
        plain_rate,
        seqs.len() / (h * scene.model.nu()),
        range.0,
        range.1,
        range.2
    );
}

/// Peak resident set size of this process (MB), from /proc.
pub fn peak_rss_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// The median, 90th percentile and maximum (ms) of round-trip times `times` (s): the nearest-rank quantiles.
pub fn round_trip_summary(mut times: Vec<f64>) -> (f64, f64, f64) {
    if times.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    times.sort_by(f64::total_cmp);
    let at = |q: f64| times[((times.len() - 1) as f64 * q).round() as usize] * 1e3;
    (at(0.5), at(0.9), at(1.0))
}

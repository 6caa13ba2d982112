//! Instruction counts of the rollout engine against a plain `mj_step` loop: the same 32 sequences from the home
//! state, one thread. Wall-clock ratios on a shared machine swing by ±20 %; instruction counts repeat exactly:
//!
//! ```text
//! cargo build --release --example engine_overhead
//! valgrind --tool=callgrind --callgrind-out-file=/tmp/cg.out target/release/examples/engine_overhead
//! callgrind_annotate --inclusive=yes /tmp/cg.out | grep -E "plain_section|RolloutEngine::rollout"
//! ```
//!
//! The engine's extra cost per physics step is the reward and the drop check (docs/performance.md).
use dexco::design::Design;
use dexco::rollout::RolloutEngine;
use dexco::scene::{ObjectSpec, Scene};
use dexco::settings::Settings;
use dexco::task::Task;

/// The plain loop: restore, set controls, step (as `dexco bench`'s, but on this thread and not inlined, so that
/// callgrind's inclusive count of this one function is the loop's whole cost).
#[inline(never)]
fn plain_section(scene: &Scene, start: &[f64], seqs: &[f64], h: usize) {
    let nu = scene.model.nu();
    let mut sim = scene.sim_at_home();
    for k in 0..seqs.len() / (h * nu) {
        sim.restore_state(start).unwrap();
        for t in 0..h {
            let off = (k * h + t) * nu;
            sim.ctrl_mut().copy_from_slice(&seqs[off..off + nu]);
            sim.step_n(dexco::rollout::DEFAULT_SUBSTEPS);
        }
    }
}

/// The same sequences through the rollout engine (its rollouts run on the pool thread: `RolloutEngine::rollout`).
#[inline(never)]
fn engine_section(
    engine: &RolloutEngine,
    start: &[f64],
    u0: &[f64],
    seqs: &[f64],
    h: usize,
) -> u64 {
    let mut out = Vec::new();
    engine.run(start, u0, seqs, h, &mut out);
    engine.physics_steps()
}

fn main() {
    let settings = Settings::default();
    let scene = Scene::build(&Design::baseline(), &ObjectSpec::cube()).unwrap();
    let task = Task::new(&scene, settings.reward.clone());
    let seqs = dexco::bench::sample_sequences(&scene, &settings, 32, 7);
    let mut start = Vec::new();
    scene.sim_at_home().save_state(&mut start);
    let h = settings.mppi.horizon;
    let engine = RolloutEngine::new(&scene, &task, 1);
    plain_section(&scene, &start, &seqs, h);
    let steps = engine_section(&engine, &start, &scene.home.ctrl, &seqs, h);
    println!("engine physics steps {steps}");
}

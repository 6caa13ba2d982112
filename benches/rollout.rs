//! The rollout hot path: 20 candidate sequences × H = 60 control steps from the settled cube state, on all
//! threads (one stage-2 MPPI iteration). Run with `cargo bench --bench rollout`.

use criterion::{Criterion, criterion_group, criterion_main};
use dexco::design::Design;
use dexco::rollout::RolloutEngine;
use dexco::scene::{ObjectSpec, Scene};
use dexco::settings::Settings;
use dexco::task::{Task, TaskConfig};

fn rollouts(c: &mut Criterion) {
    let scene = Scene::build(&Design::baseline(), &ObjectSpec::cube()).expect("baseline scene");
    let task = Task::new(&scene, TaskConfig::default());
    let settings = Settings::default();
    let seqs = dexco::bench::sample_sequences(&scene, &settings, 20, 1);
    let mut start = Vec::new();
    scene.sim_at_home().save_state(&mut start);
    for threads in [1, 2] {
        let engine = RolloutEngine::new(&scene, &task, threads);
        let mut out = Vec::new();
        c.bench_function(&format!("rollouts K=20 H=60, {threads} thread(s)"), |b| {
            b.iter(|| engine.run(&start, &scene.home.ctrl, &seqs, 60, &mut out))
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = rollouts
}
criterion_main!(benches);

//! An episode's observer sees the world at the start and after every control step without changing the episode,
//! and can stop it (what the Python package records trajectories and answers Ctrl-C with).

use dexco::evaluation::{Episode, Observer, Unobserved};
use dexco::metrics::{EpisodeResult, Status};
use dexco::scene::{ObjectSpec, Scene};
use dexco::settings::{ControllerKind, Preset, Settings};
use dexco::sim::Sim;
use std::ops::ControlFlow;

fn small() -> Settings {
    let mut s = Preset::Default.settings();
    for kv in ["episode.steps=30", "mppi.samples=8", "threads=2"] {
        s.set(kv).unwrap();
    }
    s
}

fn timeless(mut r: EpisodeResult) -> EpisodeResult {
    r.wall_s = 0.0;
    r
}

/// Keeps each world's qpos and the controls, and stops after `stop_after` steps if set.
#[derive(Default)]
struct Keep {
    qpos: Vec<Vec<f64>>,
    ctrl: Vec<Vec<f64>>,
    stop_after: Option<usize>,
}

impl Observer for Keep {
    fn start(&mut self, sim: &Sim) {
        self.qpos.push(sim.qpos().to_vec());
    }
    fn step(&mut self, steps: usize, u: &[f64], sim: &Sim) -> ControlFlow<()> {
        self.qpos.push(sim.qpos().to_vec());
        self.ctrl.push(u.to_vec());
        if self.stop_after == Some(steps) {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    }
}

fn observed(scene: &Scene, settings: &Settings, keep: &mut Keep) -> EpisodeResult {
    Episode::new(scene, ControllerKind::Mppi, settings, 3).run(keep)
}

#[test]
fn observing_changes_nothing_and_sees_every_control_step() {
    let settings = small();
    let scene = Scene::build(&Preset::Default.hand(), &ObjectSpec::cube()).unwrap();
    let plain = Episode::new(&scene, ControllerKind::Mppi, &settings, 3).run(&mut Unobserved);
    let mut keep = Keep::default();
    let seen = observed(&scene, &settings, &mut keep);
    assert_eq!(timeless(seen), timeless(plain.clone()));
    assert_eq!(plain.steps, 30, "{plain:?}");
    assert_eq!((keep.qpos.len(), keep.ctrl.len()), (31, 30));
    assert_eq!(keep.qpos[0], scene.home.qpos);
    // The object moved (the states are the episode's, not one repeated).
    assert_ne!(keep.qpos[0], keep.qpos[30]);
}

#[test]
fn an_observer_stops_the_episode_where_it_says() {
    let settings = small();
    let scene = Scene::build(&Preset::Default.hand(), &ObjectSpec::cube()).unwrap();
    let mut keep = Keep {
        stop_after: Some(7),
        ..Keep::default()
    };
    let r = observed(&scene, &settings, &mut keep);
    assert_eq!((r.status, r.steps), (Status::Failed, 7), "{r:?}");
    assert!(
        r.error.as_deref().unwrap_or("").contains("control step 7"),
        "{r:?}"
    );
    assert_eq!(keep.ctrl.len(), 7);
}

/// Pairs run several at once give the episodes they give run one after another, and those `Job::run` (what
/// `dexco evaluate` and every worker run) gives, in the pairs' order, each pair's observer seeing its own
/// episode; an object without a scene fails its pairs without running them.
#[test]
fn the_runner_gives_the_same_episodes_run_at_once_as_one_after_another() {
    use dexco::evaluation::{Job, ObjectScene, Runner, Unbuilt};
    let mut settings = small();
    settings.set("episode.steps=12").unwrap();
    settings.set("threads=1").unwrap();
    let hand = dexco::hands::HandSpec::allegro();
    let design = Preset::Default.hand();
    let names = ["cube".to_string(), "cylinder".to_string()];
    let scenes: Vec<Scene> = names
        .iter()
        .map(|n| Scene::build_on(hand.clone(), &design, &ObjectSpec::named(n).unwrap()).unwrap())
        .collect();
    let missing = Unbuilt {
        error: "no such object".into(),
        status: Status::Failed,
    };
    let mut objects: Vec<ObjectScene> = names
        .iter()
        .zip(&scenes)
        .map(|(n, s)| ObjectScene {
            object: n,
            scene: Ok(s),
        })
        .collect();
    objects.push(ObjectScene {
        object: "nonesuch",
        scene: Err(&missing),
    });
    let pairs = [(0, 4), (0, 5), (1, 4), (1, 5), (2, 4)];
    let run = |workers: usize| {
        Runner {
            controller: ControllerKind::Mppi,
            settings: &settings,
            workers,
        }
        .run_all(&objects, &pairs, |_| Keep::default())
    };
    let (one, three) = (run(1), run(3));
    let episodes = |ran: &[(Option<EpisodeResult>, Keep)]| -> Vec<EpisodeResult> {
        ran.iter()
            .map(|(r, _)| timeless(r.clone().expect("every pair ran")))
            .collect()
    };
    assert_eq!(episodes(&three), episodes(&one));
    for ((r, keep), (o, seed)) in three.iter().zip(pairs) {
        let r = r.as_ref().unwrap();
        assert_eq!((r.object.as_str(), r.seed), (objects[o].object, seed));
        let ran = if o < 2 { 12 } else { 0 };
        assert_eq!((r.steps, keep.ctrl.len()), (ran, ran), "{r:?}");
    }
    assert_eq!(three[4].0.as_ref().unwrap().status, Status::Failed);
    let job = Job {
        hand: &hand,
        design: &design,
        objects: &names,
        seeds: &[4, 5],
        controller: ControllerKind::Mppi,
        settings: &settings,
        objective: Default::default(),
    }
    .run(&mut Unobserved);
    let from_job: Vec<EpisodeResult> = job.episodes.into_iter().map(timeless).collect();
    assert_eq!(from_job, episodes(&three)[..4]);
}

/// Counts the episodes open at once across the runner's threads.
struct Open<'a> {
    open: &'a std::sync::atomic::AtomicUsize,
    most: &'a std::sync::atomic::AtomicUsize,
}

impl Observer for Open<'_> {
    fn episode(&mut self, _index: usize, _object: &str, _seed: u64, _from_step: usize) {
        use std::sync::atomic::Ordering::SeqCst;
        let now = self.open.fetch_add(1, SeqCst) + 1;
        self.most.fetch_max(now, SeqCst);
    }

    fn finished(&mut self, _done: &[EpisodeResult]) -> ControlFlow<()> {
        self.open.fetch_sub(1, std::sync::atomic::Ordering::SeqCst);
        ControlFlow::Continue(())
    }
}

/// `workers` pairs at once means at most that many episodes open, however the episodes' rollout threads wait:
/// a pool whose waiting threads take up further pairs (rayon's) held all 8 of these open at once with 2 workers.
#[test]
fn the_runner_holds_no_more_episodes_open_than_its_workers() {
    use dexco::evaluation::{ObjectScene, Runner};
    let mut settings = small();
    settings.set("episode.steps=10").unwrap();
    let scene = Scene::build(&Preset::Default.hand(), &ObjectSpec::cube()).unwrap();
    let objects = [ObjectScene {
        object: "cube",
        scene: Ok(&scene),
    }];
    let pairs: Vec<(usize, u64)> = (0..8).map(|seed| (0, seed)).collect();
    let (open, most) = Default::default();
    let ran = Runner {
        controller: ControllerKind::Mppi,
        settings: &settings,
        workers: 2,
    }
    .run_all(&objects, &pairs, |_| Open {
        open: &open,
        most: &most,
    });
    assert!(ran.iter().all(|(r, _)| r.is_some()));
    assert_eq!(most.into_inner(), 2);
}

//! dexco co-designs a dexterous robot hand (an Allegro right hand, palm up, in MuJoCo) and its controller for
//! in-hand rotation about the vertical axis: MPPI scores each candidate hand in closed loop, Bayesian optimisation
//! searches the hand's physical parameters (first one at a time, then the ones that matter jointly), and DIAL-MPC
//! drives the best hand, judged against the baseline on held-out objects and seeds. It implements the method of
//! *Dexterous Hand Co-Design for In-Hand Rotation* (Fay, Yi, Tolley, Wang, Su).
//!
//! Most users run the `dexco` binary (`dexco --help`; the repository's README). The library is what the binary
//! is made of, and scripts can call it directly: build a [`design::Design`], pick an object
//! ([`scene::ObjectSpec`]) and settings ([`settings::Settings`]), and run an episode:
//!
//! ```no_run
//! use dexco::settings::{ControllerKind, Settings};
//! use dexco::design::Design;
//! use dexco::scene::ObjectSpec;
//!
//! // The baseline hand with the paper's fingertip friction, on a custom 5.5 cm cube.
//! let mut design = Design::baseline();
//! let (param, value) = Design::parse_assignment("tip_friction=0.7").expect("a design parameter");
//! design.set(param, value).expect("in range");
//! let cube = ObjectSpec::named("cube:edge=0.055,friction=0.35").expect("an object spec");
//!
//! // Today's default evaluator, 4 s of MPPI (200 control steps of 0.02 s), seed 0.
//! let mut settings = Settings::default();
//! settings.set("episode.steps=200").expect("a setting");
//! let scene = dexco::scene::Scene::build(&design, &cube).expect("a scene that settles");
//! let result = dexco::evaluation::Episode::new(&scene, ControllerKind::Mppi, &settings, 0)
//!     .run(&mut dexco::evaluation::Unobserved);
//! println!(
//!     "turned {:+.2} rad, return {:.0}, dropped: {}",
//!     result.rotation_z_rad, result.return_, result.dropped
//! );
//! ```
//!
//! The modules, in the order an evaluation uses them: [`design`] (the design space), [`hands`] (a hand: its MJCF and
//! the names dexco needs), [`allegro`] and [`scene`] (the generated Allegro MJCF, objects, the settled start), [`sim`]
//! (the MuJoCo boundary, the only `unsafe`), [`task`] (the reward), [`rollout`] (parallel rollouts), [`control`]
//! (MPPI, DIAL-MPC), [`metrics`] (an episode's metrics, checkpoint and summary) and [`evaluation`] (closed-loop episodes, a
//! design on its pairs, a stored row under its lease; their threads are [`parallel`]'s), [`settings`] (settings and presets). The co-design: [`pipeline`] (the stages),
//! [`bayesopt`] (noise-aware Bayesian optimisation), [`stats`] (paired comparisons), [`sensitivity`] (parameter
//! importance), [`protocol`] (what a stored row is for: its search, controller and objective), [`store`] (SQLite or
//! PostgreSQL), [`worker`] (evaluating on other machines), [`run`] (a run as its directory holds it) and [`report`]
//! (figures, `summary.md`, `index.html`). Then [`render`] (video and frame strips), [`bench`](mod@bench), [`progress`] and [`cli`]
//! (the command line).

pub mod allegro;
pub mod bayesopt;
pub mod bench;
pub mod cli;
pub mod control;
pub mod design;
pub mod evaluation;
pub mod hands;
pub mod metrics;
pub mod morphology;
pub mod parallel;
pub mod pipeline;
pub mod progress;
pub mod protocol;
pub mod render;
pub mod report;
pub mod rollout;
pub mod run;
pub mod scene;
pub mod sensitivity;
pub mod settings;
// The MuJoCo boundary: the one module where `unsafe` is allowed (Cargo.toml denies it everywhere else).
#[allow(unsafe_code)]
pub mod sim;
pub mod stats;
pub mod store;
pub mod task;
pub mod worker;

//! The MuJoCo boundary: the only module with `unsafe` and raw MuJoCo calls.
//!
//! [`Model`] is a compiled model, shared read-only by all worker threads (`&Model` is `Sync`). [`Sim`] owns one
//! `mjData` for one worker. Nothing here lets a caller's value reach `mju_error`: models come only from MJCF text
//! (errors are returned, not raised), state buffers are length-checked, ids are bounds-checked, and MuJoCo's
//! warnings (which it raises when a simulation diverges, then silently resets the state) are read from the
//! warning counters instead of being printed.
//!
//! **MuJoCo errors.** `mju_error` ends the process unless a user error handler is installed, and MuJoCo must not
//! continue after an error (a handler that returns lets the step go on with a failed allocation). dexco's handler
//! (`on_mujoco_error`, in `errors`) unwinds instead: it is an `extern "C-unwind"` function that raises a Rust
//! panic carrying MuJoCo's message, and every MuJoCo call that can raise an error is declared `extern "C-unwind"`
//! there, so the unwind crosses the FFI boundary under the ABI that permits it. [`contain`] catches it and returns
//! the message as a [`MujocoError`]. Why this is sound:
//! - the frames unwound between the handler and the call are MuJoCo's C frames: they carry unwind tables
//!   (`.eh_frame`, which the x86-64 ABI requires and libmujoco ships) and no cleanups, so unwinding only pops them;
//! - what those frames leave behind is the `mjData` of the failed call (its arena stack marked but not freed,
//!   results half-computed). The `mjModel` is read-only in every call declared there except `mj_setConst`, whose
//!   model is a private copy being built. [`contain`]'s callers drop everything the closure touched — the
//!   evaluation's simulations, rollout engine and scene — so no half-done `mjData` is ever stepped again;
//! - MuJoCo keeps no global state across `mju_error` that the unwind skips: errors raised again and again on the
//!   same threads are each caught and later simulations are bit-identical to a fresh process's (test
//!   `mujoco_errors_are_contained_and_leave_no_trace`).
//!
//! Calls through mujoco-rs (compiling, `mj_makeData`, `mj_copyModel`) are declared `extern "C"`; they raise
//! errors only when memory runs out, and MuJoCo's compiler catches its own errors and returns them as text.
//!
//! The files: `errors` (the hooks and [`contain`], the calls that can raise declared with the ABI that unwinds),
//! `model` ([`Model`]: its sizes, names and arrays), `data` ([`Sim`]: one `mjData`, its state, contacts and
//! divergence) and `render` (the offscreen [`Renderer`] and the render copies of a model).

mod data;
mod errors;
mod model;
mod render;

pub use data::{Contact, Divergence, Sim};
pub use errors::{MujocoError, contain};
pub use model::{Model, ObjKind};
pub use render::{CameraView, RenderError, Renderer};

/// What went wrong at the MuJoCo boundary.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The MJCF text did not compile; the message is MuJoCo's.
    #[error("MuJoCo could not compile the model: {0}")]
    Compile(String),
    /// A state buffer of the wrong size was given.
    #[error("state buffer has {got} values, the model needs {needed}")]
    StateSize { got: usize, needed: usize },
    /// A name was not found in the model.
    #[error("the model has no {kind} named '{name}'")]
    UnknownName { kind: &'static str, name: String },
    /// A physics time step that is not positive and finite.
    #[error("time step {0} must be positive and finite")]
    TimeStep(f64),
    /// A solver iteration limit outside MuJoCo's range.
    #[error("{what} {n} must be between 1 and {}", i32::MAX)]
    Iterations { what: &'static str, n: usize },
}

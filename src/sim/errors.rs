//! MuJoCo's errors and warnings: the hooks that silence warnings and turn `mju_error` into an unwind, [`contain`]
//! that catches it, and the MuJoCo calls that can raise it, declared with the ABI that lets the unwind pass (the
//! module docs of [`crate::sim`] say why this is sound).

use mujoco_rs::mujoco_c as ffi;
use std::ffi::{CStr, c_char};
use std::sync::Once;

/// MuJoCo prints every warning to stdout and appends it to `MUJOCO_LOG.TXT` in the working directory. dexco reads
/// the warning counters instead (see [`Sim::divergence`](super::Sim::divergence)), so the text is dropped.
unsafe extern "C" fn silent_warning(_message: *const c_char) {}

/// An error MuJoCo raised (`mju_error`) inside a [`contain`]ed call; the text is MuJoCo's message.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("MuJoCo error: {0}")]
pub struct MujocoError(pub String);

// MuJoCo's error hook with the ABI that lets it unwind. Declared here rather than taken from mujoco-rs, whose
// declaration has the `"C"` function type (a handler of that type must not unwind).
unsafe extern "C" {
    #[link_name = "mju_user_error"]
    static mut MJU_USER_ERROR: Option<unsafe extern "C-unwind" fn(*const c_char)>;
}

// The MuJoCo functions that can raise `mju_error` on a model or state they are given, declared with the ABI that
// lets the error handler's unwind pass through them (mujoco-rs declares them `"C"`, under which it must not).
unsafe extern "C-unwind" {
    pub(super) fn mj_step(m: *const ffi::mjModel, d: *mut ffi::mjData);
    pub(super) fn mj_forward(m: *const ffi::mjModel, d: *mut ffi::mjData);
    pub(super) fn mj_setConst(m: *mut ffi::mjModel, d: *mut ffi::mjData);
    pub(super) fn mj_resetData(m: *const ffi::mjModel, d: *mut ffi::mjData);
    pub(super) fn mj_resetDataKeyframe(m: *const ffi::mjModel, d: *mut ffi::mjData, key: i32);
    pub(super) fn mj_setState(
        m: *const ffi::mjModel,
        d: *mut ffi::mjData,
        state: *const f64,
        spec: i32,
    );
}

/// MuJoCo's error handler: turns `mju_error` into an unwind that [`contain`] catches (the module docs of `sim`
/// say why this is sound). `resume_unwind` does not run the panic hook, so nothing is printed.
unsafe extern "C-unwind" fn on_mujoco_error(message: *const c_char) {
    let text = if message.is_null() {
        String::from("(no message)")
    } else {
        // SAFETY: MuJoCo passes a NUL-terminated message that lives for the duration of the call; it is copied.
        unsafe { CStr::from_ptr(message) }
            .to_string_lossy()
            .trim()
            .to_string()
    };
    std::panic::resume_unwind(Box::new(MujocoError(text)));
}

static QUIET: Once = Once::new();

/// Installs dexco's MuJoCo hooks (once): silent warnings, unwinding errors. Every [`Model`](super::Model)
/// constructor calls it, so no MuJoCo call on a dexco model runs before it.
pub(super) fn install_hooks() {
    QUIET.call_once(|| {
        // SAFETY: `mju_user_warning` and `mju_user_error` are MuJoCo's global hooks; they are written once, before
        // any simulation runs (guarded by `Once`, which also orders the write before every later call). The warning
        // hook never unwinds; the error hook unwinds under "C-unwind" (the module docs of `sim`).
        unsafe {
            ffi::mju_user_warning = Some(silent_warning);
            MJU_USER_ERROR = Some(on_mujoco_error);
        }
    });
}

/// Runs `f`, returning MuJoCo's message if MuJoCo raised an error inside it. The caller must drop whatever
/// simulation the closure used (it is left mid-step); the model it ran is intact. Panics that are not MuJoCo
/// errors (bugs) go on unwinding.
pub fn contain<T>(f: impl FnOnce() -> T) -> Result<T, MujocoError> {
    install_hooks();
    // AssertUnwindSafe: after an error the caller drops every simulation the closure touched (see above).
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(v) => Ok(v),
        Err(payload) => match payload.downcast::<MujocoError>() {
            Ok(e) => Err(*e),
            Err(other) => std::panic::resume_unwind(other),
        },
    }
}

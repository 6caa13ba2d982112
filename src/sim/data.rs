//! One worker's simulation ([`Sim`]): an `mjData` on a shared [`Model`], its state, contacts and divergence.

use super::SimError;
use super::errors::{mj_forward, mj_resetData, mj_resetDataKeyframe, mj_setState, mj_step};
use super::model::{Model, STATE_SPEC};
use mujoco_rs::mujoco_c as ffi;
use mujoco_rs::prelude::{MjData, MjModel};

/// Why a simulation is judged to have diverged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Divergence {
    /// MuJoCo found NaN/huge accelerations and reset the state (mjWARN_BADQACC).
    BadAcceleration,
    /// MuJoCo found NaN/huge velocities (mjWARN_BADQVEL).
    BadVelocity,
    /// MuJoCo found NaN/huge positions (mjWARN_BADQPOS).
    BadPosition,
    /// A position or velocity is not finite or absurdly large.
    NonFinite,
}

/// One contact, as dexco reads it.
#[derive(Debug, Clone, Copy)]
pub struct Contact {
    /// Index in this step's contact list.
    pub index: usize,
    pub geom1: usize,
    pub geom2: usize,
    /// Signed distance (m); negative is penetration.
    pub dist: f64,
    /// Contact point (world).
    pub pos: [f64; 3],
    /// Contact frame rows; the first is the normal, pointing from geom1 to geom2.
    pub frame: [f64; 9],
}

/// One worker's simulation: an `mjData` bound to a shared [`Model`].
pub struct Sim<'m> {
    model: &'m Model,
    pub(super) data: MjData<&'m MjModel>,
}

impl<'m> Sim<'m> {
    fn raw_data(model: &Model) -> MjData<&MjModel> {
        model.raw.make_data()
    }

    /// A fresh simulation at the model's default state (`qpos0`).
    pub fn new(model: &'m Model) -> Sim<'m> {
        let mut sim = Sim {
            model,
            data: Self::raw_data(model),
        };
        sim.forward();
        sim
    }

    /// The model this simulation runs.
    pub fn model(&self) -> &'m Model {
        self.model
    }

    fn d(&self) -> &ffi::mjData {
        self.data.ffi()
    }

    /// Resets to the default state.
    pub fn reset(&mut self) {
        // SAFETY: model and data are valid and belong together.
        unsafe { mj_resetData(self.model.ffi(), self.data.ffi_mut()) };
    }

    /// Resets to keyframe `key` (checked against the model's keyframe count).
    pub fn reset_to_key(&mut self, key: usize) -> Result<(), SimError> {
        if key >= self.model.ffi().nkey as usize {
            return Err(SimError::UnknownName {
                kind: "keyframe",
                name: key.to_string(),
            });
        }
        // SAFETY: model and data are valid and belong together; `key` is in range (checked above), so
        // mj_resetDataKeyframe does not raise mju_error.
        unsafe { mj_resetDataKeyframe(self.model.ffi(), self.data.ffi_mut(), key as i32) };
        Ok(())
    }

    /// One physics step (`mj_step`).
    pub fn step(&mut self) {
        // SAFETY: model and data are valid and belong together.
        unsafe { mj_step(self.model.ffi(), self.data.ffi_mut()) };
    }

    /// `n` physics steps.
    pub fn step_n(&mut self, n: usize) {
        for _ in 0..n {
            self.step();
        }
    }

    /// Computes positions, velocities, contacts and forces for the current state without stepping.
    pub fn forward(&mut self) {
        // SAFETY: model and data are valid and belong together.
        unsafe { mj_forward(self.model.ffi(), self.data.ffi_mut()) };
    }

    /// Length of a saved state.
    pub fn state_size(&self) -> usize {
        self.model.state_size()
    }

    /// Saves the full integration state into `buf` (resized as needed).
    pub fn save_state(&self, buf: &mut Vec<f64>) {
        buf.resize(self.state_size(), 0.0);
        // SAFETY: `buf` holds exactly mj_stateSize(STATE_SPEC) values, which is what mj_getState writes.
        unsafe {
            ffi::mj_getState(
                self.model.ffi(),
                self.d(),
                buf.as_mut_ptr(),
                STATE_SPEC as i32,
            )
        };
    }

    /// Restores a state saved by [`Sim::save_state`] on a simulation of the same model.
    pub fn restore_state(&mut self, buf: &[f64]) -> Result<(), SimError> {
        let needed = self.state_size();
        if buf.len() != needed {
            return Err(SimError::StateSize {
                got: buf.len(),
                needed,
            });
        }
        // SAFETY: `buf` has exactly the number of values mj_setState reads for STATE_SPEC.
        unsafe {
            mj_setState(
                self.model.ffi(),
                self.data.ffi_mut(),
                buf.as_ptr(),
                STATE_SPEC as i32,
            )
        };
        Ok(())
    }

    /// Simulation time (s).
    pub fn time(&self) -> f64 {
        self.d().time
    }

    fn slice(&self, ptr: *const f64, len: usize) -> &[f64] {
        if len == 0 {
            return &[];
        }
        // SAFETY: callers pass an mjData array pointer with its MuJoCo-defined length; it lives as long as the data.
        unsafe { std::slice::from_raw_parts(ptr, len) }
    }

    fn slice_mut(&mut self, field: fn(&ffi::mjData) -> *mut f64, len: usize) -> &mut [f64] {
        let ptr = field(self.d());
        if len == 0 {
            return &mut [];
        }
        // SAFETY: as in `slice`; `&mut self` makes the access exclusive.
        unsafe { std::slice::from_raw_parts_mut(ptr, len) }
    }

    /// Joint positions.
    pub fn qpos(&self) -> &[f64] {
        self.slice(self.d().qpos, self.model.nq())
    }
    /// Joint positions, writable.
    pub fn qpos_mut(&mut self) -> &mut [f64] {
        let n = self.model.nq();
        self.slice_mut(|d| d.qpos, n)
    }
    /// Joint velocities.
    pub fn qvel(&self) -> &[f64] {
        self.slice(self.d().qvel, self.model.nv())
    }
    /// Joint velocities, writable.
    pub fn qvel_mut(&mut self) -> &mut [f64] {
        let n = self.model.nv();
        self.slice_mut(|d| d.qvel, n)
    }
    /// Controls.
    pub fn ctrl(&self) -> &[f64] {
        self.slice(self.d().ctrl, self.model.nu())
    }
    /// Controls, writable (MuJoCo clamps them to the control range when the actuator is ctrllimited).
    pub fn ctrl_mut(&mut self) -> &mut [f64] {
        let n = self.model.nu();
        self.slice_mut(|d| d.ctrl, n)
    }

    /// Each actuator's transmission length (gear × joint position or tendon length) at the current kinematics:
    /// the control a position actuator needs to hold the present posture.
    pub fn actuator_length(&self) -> &[f64] {
        self.slice(self.d().actuator_length, self.model.nu())
    }

    fn vec3(&self, ptr: *const f64, count: usize, id: usize) -> [f64; 3] {
        assert!(id < count, "id {id} out of range {count}");
        let s = self.slice(ptr, count * 3);
        [s[3 * id], s[3 * id + 1], s[3 * id + 2]]
    }

    /// Body position (world).
    pub fn body_pos(&self, body: usize) -> [f64; 3] {
        self.vec3(self.d().xpos, self.model.nbody(), body)
    }
    /// Body orientation quaternion (w, x, y, z; world).
    pub fn body_quat(&self, body: usize) -> [f64; 4] {
        assert!(body < self.model.nbody());
        let s = self.slice(self.d().xquat, self.model.nbody() * 4);
        [
            s[4 * body],
            s[4 * body + 1],
            s[4 * body + 2],
            s[4 * body + 3],
        ]
    }
    /// Body rotation matrix (row-major; world).
    pub fn body_mat(&self, body: usize) -> [f64; 9] {
        assert!(body < self.model.nbody());
        let s = self.slice(self.d().xmat, self.model.nbody() * 9);
        let mut m = [0.0; 9];
        m.copy_from_slice(&s[9 * body..9 * body + 9]);
        m
    }
    /// Geom position (world).
    pub fn geom_pos(&self, geom: usize) -> [f64; 3] {
        self.vec3(self.d().geom_xpos, self.model.ngeom(), geom)
    }
    /// Site position (world).
    pub fn site_pos(&self, site: usize) -> [f64; 3] {
        self.vec3(self.d().site_xpos, self.model.ffi().nsite as usize, site)
    }

    /// Number of contacts in the current step.
    pub fn ncon(&self) -> usize {
        self.d().ncon.max(0) as usize
    }

    /// The contacts of the current step.
    pub fn contacts(&self) -> impl Iterator<Item = Contact> + '_ {
        let n = self.ncon();
        let base = self.d().contact;
        (0..n).map(move |i| {
            // SAFETY: `contact` holds `ncon` initialised entries after a step or forward.
            let c = unsafe { &*base.add(i) };
            Contact {
                index: i,
                geom1: c.geom[0].max(0) as usize,
                geom2: c.geom[1].max(0) as usize,
                dist: c.dist,
                pos: c.pos,
                frame: c.frame,
            }
        })
    }

    /// The force of contact `index` in world coordinates, as exerted on its second geom by the first.
    pub fn contact_force_world(&self, contact: &Contact) -> [f64; 3] {
        assert!(contact.index < self.ncon());
        let mut local = [0.0f64; 6];
        // SAFETY: the index is below ncon (checked); `local` has the 6 values mj_contactForce writes.
        unsafe {
            ffi::mj_contactForce(self.model.ffi(), self.d(), contact.index as i32, &mut local)
        };
        let f = &contact.frame;
        // The frame's rows are the contact axes, so world = frameᵀ · local.
        [
            f[0] * local[0] + f[3] * local[1] + f[6] * local[2],
            f[1] * local[0] + f[4] * local[1] + f[7] * local[2],
            f[2] * local[0] + f[5] * local[1] + f[8] * local[2],
        ]
    }

    /// Whether the simulation has diverged since the warnings were last cleared.
    pub fn divergence(&self) -> Option<Divergence> {
        let w = &self.d().warning;
        if w[ffi::mjtWarning::mjWARN_BADQACC as usize].number > 0 {
            return Some(Divergence::BadAcceleration);
        }
        if w[ffi::mjtWarning::mjWARN_BADQVEL as usize].number > 0 {
            return Some(Divergence::BadVelocity);
        }
        if w[ffi::mjtWarning::mjWARN_BADQPOS as usize].number > 0 {
            return Some(Divergence::BadPosition);
        }
        let bad = |x: &f64| !x.is_finite() || x.abs() > 1e6;
        if self.qpos().iter().any(bad) || self.qvel().iter().any(bad) {
            return Some(Divergence::NonFinite);
        }
        None
    }

    /// Clears MuJoCo's warning counters.
    pub fn clear_warnings(&mut self) {
        // SAFETY: exclusive access through `&mut self`; the warning array is plain data.
        let d = unsafe { self.data.ffi_mut() };
        for w in d.warning.iter_mut() {
            w.number = 0;
            w.lastinfo = 0;
        }
    }
}

//! A compiled model ([`Model`]): its sizes, its named elements and its arrays, read and written in place.

use super::SimError;
use super::errors::{install_hooks, mj_setConst};
use mujoco_rs::mujoco_c as ffi;
use mujoco_rs::prelude::MjModel;
use std::ffi::{CStr, CString};

/// Kinds of named model elements that dexco looks up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObjKind {
    Body,
    Joint,
    Geom,
    Site,
    Actuator,
    Pair,
    Key,
    Tendon,
}

impl ObjKind {
    fn raw(self) -> ffi::mjtObj {
        match self {
            ObjKind::Body => ffi::mjtObj::mjOBJ_BODY,
            ObjKind::Joint => ffi::mjtObj::mjOBJ_JOINT,
            ObjKind::Geom => ffi::mjtObj::mjOBJ_GEOM,
            ObjKind::Site => ffi::mjtObj::mjOBJ_SITE,
            ObjKind::Actuator => ffi::mjtObj::mjOBJ_ACTUATOR,
            ObjKind::Pair => ffi::mjtObj::mjOBJ_PAIR,
            ObjKind::Key => ffi::mjtObj::mjOBJ_KEY,
            ObjKind::Tendon => ffi::mjtObj::mjOBJ_TENDON,
        }
    }
    fn label(self) -> &'static str {
        match self {
            ObjKind::Body => "body",
            ObjKind::Joint => "joint",
            ObjKind::Geom => "geom",
            ObjKind::Site => "site",
            ObjKind::Actuator => "actuator",
            ObjKind::Pair => "contact pair",
            ObjKind::Key => "keyframe",
            ObjKind::Tendon => "tendon",
        }
    }
}

/// A compiled MuJoCo model.
pub struct Model {
    pub(super) raw: MjModel,
}

// `MjModel: Send + Sync` (mujoco-rs), so `Model` is too; checked at compile time.
const _: () = {
    const fn assert_send_sync<T: Send + Sync>() {}
    assert_send_sync::<Model>();
};

/// Defines a read accessor and an in-place write accessor for an `mjModel` array of `rows × width` values.
macro_rules! model_arrays {
    ($($(#[$doc:meta])* $name:ident, $name_mut:ident : $ty:ty, $rows:ident * $width:expr;)*) => {
        $(
            $(#[$doc])*
            pub fn $name(&self) -> &[$ty] {
                let m = self.raw.ffi();
                let len = m.$rows as usize * $width;
                if len == 0 { return &[]; }
                // SAFETY: MuJoCo allocates this array with exactly `rows × width` elements for the model's
                // lifetime; the borrow of `self` keeps the model alive and unmodified.
                unsafe { std::slice::from_raw_parts(m.$name, len) }
            }
            $(#[$doc])*
            /// (In place: valid for parameters that MuJoCo allows to change after compilation.)
            pub fn $name_mut(&mut self) -> &mut [$ty] {
                // SAFETY: `&mut self` gives exclusive access to the model; the array has `rows × width` elements.
                let m = unsafe { self.raw.ffi_mut() };
                let len = m.$rows as usize * $width;
                if len == 0 { return &mut []; }
                // SAFETY: as above; the pointer stays valid while the model lives.
                unsafe { std::slice::from_raw_parts_mut(m.$name, len) }
            }
        )*
    };
}

impl Model {
    /// Compiles a model from MJCF text. Errors (bad XML, bad values) come back as [`SimError::Compile`].
    pub fn from_xml(xml: &str) -> Result<Model, SimError> {
        install_hooks();
        MjModel::from_xml_string(xml)
            .map(|raw| Model { raw })
            .map_err(|e| SimError::Compile(e.to_string()))
    }

    /// A deep copy (`mj_copyModel`): the way to get a second model to edit in place.
    pub fn duplicate(&self) -> Model {
        Model {
            raw: self.raw.clone(),
        }
    }

    pub(super) fn ffi(&self) -> &ffi::mjModel {
        self.raw.ffi()
    }

    /// Number of sites.
    pub fn nsite(&self) -> usize {
        self.ffi().nsite as usize
    }

    /// Number of position coordinates.
    pub fn nq(&self) -> usize {
        self.ffi().nq as usize
    }
    /// Number of degrees of freedom.
    pub fn nv(&self) -> usize {
        self.ffi().nv as usize
    }
    /// Number of actuators.
    pub fn nu(&self) -> usize {
        self.ffi().nu as usize
    }
    /// Number of bodies (world included).
    pub fn nbody(&self) -> usize {
        self.ffi().nbody as usize
    }
    /// Number of geoms.
    pub fn ngeom(&self) -> usize {
        self.ffi().ngeom as usize
    }
    /// Number of explicit contact pairs.
    pub fn npair(&self) -> usize {
        self.ffi().npair as usize
    }
    /// Number of joints.
    pub fn njnt(&self) -> usize {
        self.ffi().njnt as usize
    }
    /// Number of tendons.
    pub fn ntendon(&self) -> usize {
        self.ffi().ntendon as usize
    }
    /// Physics time step (s).
    pub fn timestep(&self) -> f64 {
        self.ffi().opt.timestep
    }
    /// Gravity vector (m/s²).
    pub fn gravity(&self) -> [f64; 3] {
        self.ffi().opt.gravity
    }

    /// Constraint solver iterations (`opt.iterations`).
    pub fn solver_iterations(&self) -> usize {
        self.ffi().opt.iterations as usize
    }
    /// Line-search iterations of the solver (`opt.ls_iterations`).
    pub fn ls_iterations(&self) -> usize {
        self.ffi().opt.ls_iterations as usize
    }

    /// Sets the physics options a planning model may change: the time step (s, positive and finite) and the
    /// solver's iteration limits (at least 1). Values outside that are refused, so none reaches MuJoCo.
    pub fn set_options(
        &mut self,
        timestep: f64,
        iterations: usize,
        ls_iterations: usize,
    ) -> Result<(), SimError> {
        if !(timestep.is_finite() && timestep > 0.0) {
            return Err(SimError::TimeStep(timestep));
        }
        let count = |n: usize, what: &'static str| {
            i32::try_from(n)
                .ok()
                .filter(|&n| n >= 1)
                .ok_or(SimError::Iterations { what, n })
        };
        let (iterations, ls_iterations) = (
            count(iterations, "solver iterations")?,
            count(ls_iterations, "line-search iterations")?,
        );
        // SAFETY: `&mut self` gives exclusive access to the model; these are plain option fields that MuJoCo reads
        // at each step, and the values were checked above to be in the ranges MuJoCo accepts.
        let opt = unsafe { &mut self.raw.ffi_mut().opt };
        opt.timestep = timestep;
        opt.iterations = iterations;
        opt.ls_iterations = ls_iterations;
        Ok(())
    }

    /// The id of a named element, or `None`.
    pub fn find(&self, kind: ObjKind, name: &str) -> Option<usize> {
        let cname = CString::new(name).ok()?;
        // SAFETY: the model pointer is valid and `cname` is a NUL-terminated string that outlives the call.
        let id = unsafe { ffi::mj_name2id(self.ffi(), kind.raw() as i32, cname.as_ptr()) };
        (id >= 0).then_some(id as usize)
    }

    /// The id of a named element, or an error naming it.
    pub fn id(&self, kind: ObjKind, name: &str) -> Result<usize, SimError> {
        self.find(kind, name).ok_or_else(|| SimError::UnknownName {
            kind: kind.label(),
            name: name.to_string(),
        })
    }

    /// The name of an element, if it has one.
    pub fn name(&self, kind: ObjKind, id: usize) -> Option<String> {
        // SAFETY: the model pointer is valid; mj_id2name returns NULL for out-of-range ids or unnamed elements,
        // and otherwise a pointer into the model's name buffer, valid while the model lives (copied out here).
        let ptr = unsafe { ffi::mj_id2name(self.ffi(), kind.raw() as i32, id as i32) };
        if ptr.is_null() {
            return None;
        }
        // SAFETY: non-NULL pointers from mj_id2name are NUL-terminated strings.
        Some(
            unsafe { CStr::from_ptr(ptr) }
                .to_string_lossy()
                .into_owned(),
        )
    }

    /// Recomputes the constants MuJoCo derives at compile time (`mj_setConst`), after masses or inertias changed.
    pub fn recompute_constants(&mut self) {
        /// Frees the scratch data on every way out, the unwind of a MuJoCo error raised in mj_setConst included.
        struct Scratch(*mut ffi::mjData);
        impl Drop for Scratch {
            fn drop(&mut self) {
                // SAFETY: the pointer came from mj_makeData, is non-NULL and is freed only here.
                unsafe { ffi::mj_deleteData(self.0) }
            }
        }
        // SAFETY: the model pointer is valid and exclusively borrowed; the scratch data is made for this model,
        // checked for NULL (allocation failure), used once by mj_setConst and freed by its guard.
        unsafe {
            let m = self.raw.ffi_mut() as *mut ffi::mjModel;
            let scratch = ffi::mj_makeData(m);
            if scratch.is_null() {
                return;
            }
            let scratch = Scratch(scratch);
            mj_setConst(m, scratch.0);
        }
    }

    /// Length of a state saved by [`Sim::save_state`](super::Sim::save_state).
    pub fn state_size(&self) -> usize {
        // SAFETY: the model pointer is valid; the signature is a valid combination of mjtState bits.
        unsafe { ffi::mj_stateSize(self.ffi(), STATE_SPEC as i32) as usize }
    }

    model_arrays! {
        /// Joint damping per dof.
        dof_damping, dof_damping_mut: f64, nv * 1;
        /// Joint armature per dof.
        dof_armature, dof_armature_mut: f64, nv * 1;
        /// Joint friction loss per dof.
        dof_frictionloss, dof_frictionloss_mut: f64, nv * 1;
        /// Joint ranges, (lo, hi) per joint.
        jnt_range, jnt_range_mut: f64, njnt * 2;
        /// First qpos address of each joint.
        jnt_qposadr, jnt_qposadr_mut: i32, njnt * 1;
        /// First dof address of each joint.
        jnt_dofadr, jnt_dofadr_mut: i32, njnt * 1;
        /// Actuator gain parameters (10 per actuator).
        actuator_gainprm, actuator_gainprm_mut: f64, nu * 10;
        /// Actuator bias parameters (10 per actuator).
        actuator_biasprm, actuator_biasprm_mut: f64, nu * 10;
        /// Actuator control ranges, (lo, hi) per actuator.
        actuator_ctrlrange, actuator_ctrlrange_mut: f64, nu * 2;
        /// Actuator transmission targets (joint id, unused) per actuator.
        actuator_trnid, actuator_trnid_mut: i32, nu * 2;
        /// Body masses.
        body_mass, body_mass_mut: f64, nbody * 1;
        /// Body principal inertias.
        body_inertia, body_inertia_mut: f64, nbody * 3;
        /// Mass of each body's subtree.
        body_subtreemass, body_subtreemass_mut: f64, nbody * 1;
        /// Parent of each body.
        body_parentid, body_parentid_mut: i32, nbody * 1;
        /// Geom friction (slide, spin, roll).
        geom_friction, geom_friction_mut: f64, ngeom * 3;
        /// Geom sizes.
        geom_size, geom_size_mut: f64, ngeom * 3;
        /// Geom position in the body frame.
        geom_pos, geom_pos_mut: f64, ngeom * 3;
        /// Body of each geom.
        geom_bodyid, geom_bodyid_mut: i32, ngeom * 1;
        /// First geom of each body.
        body_geomadr, body_geomadr_mut: i32, nbody * 1;
        /// Geom solref.
        geom_solref, geom_solref_mut: f64, ngeom * 2;
        /// Geom solimp.
        geom_solimp, geom_solimp_mut: f64, ngeom * 5;
        /// Explicit pair: first geom.
        pair_geom1, pair_geom1_mut: i32, npair * 1;
        /// Explicit pair: second geom.
        pair_geom2, pair_geom2_mut: i32, npair * 1;
        /// Explicit pair friction (5 per pair).
        pair_friction, pair_friction_mut: f64, npair * 5;
        /// Explicit pair solref.
        pair_solref, pair_solref_mut: f64, npair * 2;
        /// Explicit pair solimp.
        pair_solimp, pair_solimp_mut: f64, npair * 5;
        /// Geom collision type bits (0: only explicit pairs touch it).
        geom_contype, geom_contype_mut: i32, ngeom * 1;
        /// Geom collision affinity bits.
        geom_conaffinity, geom_conaffinity_mut: i32, ngeom * 1;
        /// Geom type (`mjtGeom`: 2 sphere, 3 capsule, 6 box, 7 mesh, …).
        geom_type, geom_type_mut: i32, ngeom * 1;
        /// Geom bounding box in the geom frame: centre (3), then half-sizes (3).
        geom_aabb, geom_aabb_mut: f64, ngeom * 6;
        /// Body position in the parent frame.
        body_pos, body_pos_mut: f64, nbody * 3;
        /// Body orientation in the parent frame (w, x, y, z).
        body_quat, body_quat_mut: f64, nbody * 4;
        /// The body each joint moves.
        jnt_bodyid, jnt_bodyid_mut: i32, njnt * 1;
        /// Whether each joint is limited.
        jnt_limited, jnt_limited_mut: bool, njnt * 1;
        /// Actuator transmission type (`mjtTrn`: 0 joint).
        actuator_trntype, actuator_trntype_mut: i32, nu * 1;
        /// Actuator bias type (`mjtBias`: 1 affine, what a position actuator has).
        actuator_biastype, actuator_biastype_mut: i32, nu * 1;
        /// Geom orientation in the body frame (w, x, y, z).
        geom_quat, geom_quat_mut: f64, ngeom * 4;
        /// Site position in the body frame.
        site_pos, site_pos_mut: f64, nsite * 3;
        /// Body of each site.
        site_bodyid, site_bodyid_mut: i32, nsite * 1;
        /// Geom visualisation group (0–5; MuJoCo's renderer shows 0–2 unless told otherwise).
        geom_group, geom_group_mut: i32, ngeom * 1;
        /// Actuator gear (6 per actuator; the first scales a joint or tendon transmission).
        actuator_gear, actuator_gear_mut: f64, nu * 6;
        /// Joint type (`mjtJoint`: 0 free, 1 ball, 2 slide, 3 hinge).
        jnt_type, jnt_type_mut: i32, njnt * 1;
        /// First wrap object of each tendon.
        tendon_adr, tendon_adr_mut: i32, ntendon * 1;
        /// Number of wrap objects of each tendon.
        tendon_num, tendon_num_mut: i32, ntendon * 1;
        /// Wrap object type (`mjtWrap`: 1 joint, what a fixed tendon has).
        wrap_type, wrap_type_mut: i32, nwrap * 1;
        /// Wrap object id (a joint id for a fixed tendon).
        wrap_objid, wrap_objid_mut: i32, nwrap * 1;
        /// Wrap parameter (a fixed tendon's joint coefficient).
        wrap_prm, wrap_prm_mut: f64, nwrap * 1;
        /// The reference configuration (the positions a fresh simulation starts from).
        qpos0, qpos0_mut: f64, nq * 1;
    }

    /// The model in MuJoCo's binary format (MJB): every array and name, so two models are the same model
    /// exactly when these bytes are equal.
    pub fn to_mjb(&self) -> Vec<u8> {
        // SAFETY: the model pointer is valid; mj_sizeModel only reads it.
        let size = unsafe { ffi::mj_sizeModel(self.ffi()) };
        let mut buf = vec![0u8; size as usize];
        // SAFETY: `buf` has the mj_sizeModel bytes mj_saveModel writes; a NULL file name selects the buffer.
        unsafe {
            ffi::mj_saveModel(
                self.ffi(),
                std::ptr::null(),
                buf.as_mut_ptr().cast(),
                size as _,
            )
        };
        buf
    }

    /// Number of keyframes.
    pub fn nkey(&self) -> usize {
        self.ffi().nkey as usize
    }

    /// The positions of keyframe `key`.
    pub fn key_qpos(&self, key: usize) -> &[f64] {
        assert!(key < self.nkey(), "keyframe {key} out of range");
        let nq = self.nq();
        // SAFETY: `key_qpos` holds nkey × nq values; the key is in range (asserted above).
        unsafe { std::slice::from_raw_parts(self.ffi().key_qpos.add(key * nq), nq) }
    }

    /// The controls of keyframe `key`.
    pub fn key_ctrl(&self, key: usize) -> &[f64] {
        assert!(key < self.nkey(), "keyframe {key} out of range");
        let nu = self.nu();
        if nu == 0 {
            return &[];
        }
        // SAFETY: `key_ctrl` holds nkey × nu values; the key is in range (asserted above).
        unsafe { std::slice::from_raw_parts(self.ffi().key_ctrl.add(key * nu), nu) }
    }
}

/// The state that [`Sim::save_state`](super::Sim::save_state) and [`Sim::restore_state`](super::Sim::restore_state) move: everything integration depends on,
/// warm start included, so that a rollout from a restored state is bit-identical whatever ran before it.
pub(super) const STATE_SPEC: u32 = ffi::mjtState::mjSTATE_INTEGRATION as u32;

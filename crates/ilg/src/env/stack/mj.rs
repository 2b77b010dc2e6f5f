//! A small safe layer over MuJoCo 3.3.7's C API (through `mujoco-rs`'s raw bindings): a
//! loaded model, its data, the calls the Stack env makes and the arrays it reads. Every
//! pointer is checked once where it is made; slices are bounded by the model's sizes.

use std::ffi::{CStr, CString};
use std::path::Path;
use std::ptr::NonNull;
use std::sync::Arc;

use mujoco_rs::mujoco_c as c;

/// Object kinds names are looked up under.
pub use c::mjtObj;

/// Why a model could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum MjError {
    /// The file is missing or MuJoCo rejected it.
    #[error("MuJoCo could not load the model {path}: {reason}")]
    Load {
        /// The file.
        path: String,
        /// What went wrong.
        reason: String,
    },
    /// A name the env needs is not in the model.
    #[error(
        "the model {path} has no {kind} named \"{name}\" (is it the Stack model `scripts/setup-stack` exports?)"
    )]
    Missing {
        /// The file.
        path: String,
        /// Body, site, geom, ...
        kind: &'static str,
        /// The name.
        name: String,
    },
}

/// A compiled MuJoCo model, shared read-only between the env copies.
pub struct Model {
    ptr: NonNull<c::mjModel>,
    path: String,
}

// SAFETY: a model is never written after loading; MuJoCo reads it from any thread.
unsafe impl Send for Model {}
// SAFETY: as above, shared reads only.
unsafe impl Sync for Model {}

impl Drop for Model {
    fn drop(&mut self) {
        // SAFETY: the pointer came from mj_loadModel and is dropped once.
        unsafe { c::mj_deleteModel(self.ptr.as_ptr()) }
    }
}

/// The version string of the MuJoCo library this process loaded.
pub fn version() -> String {
    // SAFETY: mj_versionString returns a static NUL-terminated string.
    unsafe { CStr::from_ptr(c::mj_versionString()) }
        .to_string_lossy()
        .into_owned()
}

impl Model {
    /// Loads a compiled model (`.mjb`).
    pub fn load(path: &Path) -> Result<Arc<Model>, MjError> {
        let shown = path.display().to_string();
        let err = |reason: String| MjError::Load {
            path: shown.clone(),
            reason,
        };
        let meta = std::fs::metadata(path).map_err(|e| err(e.to_string()))?;
        if !meta.is_file() {
            return Err(err("not a file".into()));
        }
        let cpath = CString::new(path.as_os_str().as_encoded_bytes())
            .map_err(|_| err("the path holds a NUL byte".into()))?;
        // SAFETY: a valid C string and no VFS; MuJoCo returns NULL on failure.
        let ptr = unsafe { c::mj_loadModel(cpath.as_ptr(), std::ptr::null()) };
        let ptr = NonNull::new(ptr).ok_or_else(|| {
            err(
                "not a MuJoCo 3.3.7 compiled model (mj_loadModel failed; see its warning above)"
                    .into(),
            )
        })?;
        Ok(Arc::new(Model { ptr, path: shown }))
    }

    fn raw(&self) -> &c::mjModel {
        // SAFETY: valid for the model's life.
        unsafe { self.ptr.as_ref() }
    }

    /// Position coordinates.
    pub fn nq(&self) -> usize {
        self.raw().nq as usize
    }
    /// Degrees of freedom.
    pub fn nv(&self) -> usize {
        self.raw().nv as usize
    }
    /// Actuators.
    pub fn nu(&self) -> usize {
        self.raw().nu as usize
    }
    /// Geoms.
    pub fn ngeom(&self) -> usize {
        self.raw().ngeom as usize
    }
    /// The physics time step, seconds.
    pub fn timestep(&self) -> f64 {
        self.raw().opt.timestep
    }

    /// The id of the object `name` of kind `kind`.
    pub fn id(&self, kind: mjtObj, name: &str) -> Result<usize, MjError> {
        let missing = || MjError::Missing {
            path: self.path.clone(),
            kind: match kind {
                mjtObj::mjOBJ_BODY => "body",
                mjtObj::mjOBJ_SITE => "site",
                mjtObj::mjOBJ_GEOM => "geom",
                mjtObj::mjOBJ_CAMERA => "camera",
                mjtObj::mjOBJ_JOINT => "joint",
                _ => "object",
            },
            name: name.to_string(),
        };
        let cname = CString::new(name).map_err(|_| missing())?;
        // SAFETY: valid model and C string.
        let id = unsafe { c::mj_name2id(self.ptr.as_ptr(), kind as i32, cname.as_ptr()) };
        usize::try_from(id).map_err(|_| missing())
    }

    /// qpos0, the model's reference configuration.
    pub fn qpos0(&self) -> &[f64] {
        // SAFETY: nq entries.
        unsafe { std::slice::from_raw_parts(self.raw().qpos0, self.nq()) }
    }
    /// Control ranges, two per actuator.
    pub fn ctrl_range(&self) -> &[f64] {
        // SAFETY: 2·nu entries.
        unsafe { std::slice::from_raw_parts(self.raw().actuator_ctrlrange, 2 * self.nu()) }
    }
    /// The body of every geom.
    pub fn geom_body(&self) -> &[i32] {
        // SAFETY: ngeom entries.
        unsafe { std::slice::from_raw_parts(self.raw().geom_bodyid, self.ngeom()) }
    }
    /// The group of every geom.
    pub fn geom_group(&self) -> &[i32] {
        // SAFETY: ngeom entries.
        unsafe { std::slice::from_raw_parts(self.raw().geom_group, self.ngeom()) }
    }
    /// Half-sizes of geom `g`.
    pub fn geom_size(&self, g: usize) -> [f64; 3] {
        assert!(g < self.ngeom());
        // SAFETY: 3·ngeom entries.
        let s = unsafe { std::slice::from_raw_parts(self.raw().geom_size.add(3 * g), 3) };
        [s[0], s[1], s[2]]
    }
    /// Geom `g`'s local bounding box: centre (3) then half-sizes (3).
    pub fn geom_aabb(&self, g: usize) -> [f64; 6] {
        assert!(g < self.ngeom());
        // SAFETY: 6·ngeom entries.
        let s = unsafe { std::slice::from_raw_parts(self.raw().geom_aabb.add(6 * g), 6) };
        s.try_into().expect("6 entries")
    }
    /// Vertical field of view of camera `cam`, degrees.
    pub fn cam_fovy(&self, cam: usize) -> f64 {
        assert!(cam < self.raw().ncam as usize);
        // SAFETY: ncam entries.
        unsafe { *self.raw().cam_fovy.add(cam) }
    }
    /// The integration state's size (mjSTATE_INTEGRATION).
    pub fn state_size(&self) -> usize {
        // SAFETY: valid model.
        let n =
            unsafe { c::mj_stateSize(self.ptr.as_ptr(), c::mjtState::mjSTATE_INTEGRATION as u32) };
        n as usize
    }
}

/// The simulation state of one copy of the scene.
pub struct Data {
    ptr: NonNull<c::mjData>,
    model: Arc<Model>,
}

// SAFETY: a Data is owned by one env and only touched through &mut or & of that env.
unsafe impl Send for Data {}

impl Drop for Data {
    fn drop(&mut self) {
        // SAFETY: made by mj_makeData, dropped once.
        unsafe { c::mj_deleteData(self.ptr.as_ptr()) }
    }
}

impl Clone for Data {
    fn clone(&self) -> Self {
        let d = Data::new(&self.model);
        // SAFETY: both made for the same model.
        unsafe { c::mj_copyData(d.ptr.as_ptr(), self.m(), self.ptr.as_ptr()) };
        d
    }
}

macro_rules! arrays {
    ($($(#[$doc:meta])* $name:ident, $name_mut:ident, $field:ident, $len:expr;)*) => {$(
        $(#[$doc])*
        pub fn $name(&self) -> &[f64] {
            let n = $len(&*self.model);
            // SAFETY: MuJoCo sizes this array n for this model.
            unsafe { std::slice::from_raw_parts(self.raw().$field, n) }
        }
        $(#[$doc])*
        pub fn $name_mut(&mut self) -> &mut [f64] {
            let n = $len(&*self.model);
            // SAFETY: as above, and &mut self is exclusive.
            unsafe { std::slice::from_raw_parts_mut(self.raw_mut().$field, n) }
        }
    )*};
}

impl Data {
    /// Fresh data for `model` (mj_makeData: the model's reference state).
    pub fn new(model: &Arc<Model>) -> Self {
        // SAFETY: valid model; MuJoCo aborts on out-of-memory rather than return NULL.
        let ptr = unsafe { c::mj_makeData(model.ptr.as_ptr()) };
        Data {
            ptr: NonNull::new(ptr).expect("invariant: mj_makeData returns data or aborts"),
            model: model.clone(),
        }
    }
    /// The model.
    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }
    fn m(&self) -> *const c::mjModel {
        self.model.ptr.as_ptr()
    }
    fn raw(&self) -> &c::mjData {
        // SAFETY: valid for self's life.
        unsafe { self.ptr.as_ref() }
    }
    fn raw_mut(&mut self) -> &mut c::mjData {
        // SAFETY: valid, and &mut self is exclusive.
        unsafe { self.ptr.as_mut() }
    }

    arrays! {
        /// Joint positions.
        qpos, qpos_mut, qpos, |m: &Model| m.nq();
        /// Joint velocities.
        qvel, qvel_mut, qvel, |m: &Model| m.nv();
        /// Controls.
        ctrl, ctrl_mut, ctrl, |m: &Model| m.nu();
        /// The constraint solver's warm start.
        qacc_warmstart, qacc_warmstart_mut, qacc_warmstart, |m: &Model| m.nv();
        /// Bias forces (Coriolis, centrifugal, gravity).
        qfrc_bias, qfrc_bias_mut, qfrc_bias, |m: &Model| m.nv();
    }

    /// Simulation time, seconds.
    pub fn time(&self) -> f64 {
        self.raw().time
    }

    fn vec3(&self, base: *const f64, i: usize, n: usize) -> [f64; 3] {
        assert!(i < n, "invariant: object id in range");
        // SAFETY: the array holds 3·n entries.
        let s = unsafe { std::slice::from_raw_parts(base.add(3 * i), 3) };
        [s[0], s[1], s[2]]
    }
    fn mat3(&self, base: *const f64, i: usize, n: usize) -> [f64; 9] {
        assert!(i < n, "invariant: object id in range");
        // SAFETY: the array holds 9·n entries.
        let s = unsafe { std::slice::from_raw_parts(base.add(9 * i), 9) };
        s.try_into().expect("9 entries")
    }
    fn nbody(&self) -> usize {
        self.model.raw().nbody as usize
    }
    fn nsite(&self) -> usize {
        self.model.raw().nsite as usize
    }
    fn ncam(&self) -> usize {
        self.model.raw().ncam as usize
    }

    /// A body's position (as the last kinematics pass left it).
    pub fn xpos(&self, body: usize) -> [f64; 3] {
        self.vec3(self.raw().xpos, body, self.nbody())
    }
    /// A body's orientation quaternion (w, x, y, z).
    pub fn xquat(&self, body: usize) -> [f64; 4] {
        assert!(body < self.nbody());
        // SAFETY: 4·nbody entries.
        let s = unsafe { std::slice::from_raw_parts(self.raw().xquat.add(4 * body), 4) };
        [s[0], s[1], s[2], s[3]]
    }
    /// A site's position.
    pub fn site_xpos(&self, site: usize) -> [f64; 3] {
        self.vec3(self.raw().site_xpos, site, self.nsite())
    }
    /// A site's orientation, row-major.
    pub fn site_xmat(&self, site: usize) -> [f64; 9] {
        self.mat3(self.raw().site_xmat, site, self.nsite())
    }
    /// A geom's position.
    pub fn geom_xpos(&self, geom: usize) -> [f64; 3] {
        self.vec3(self.raw().geom_xpos, geom, self.model.ngeom())
    }
    /// A geom's orientation, row-major.
    pub fn geom_xmat(&self, geom: usize) -> [f64; 9] {
        self.mat3(self.raw().geom_xmat, geom, self.model.ngeom())
    }
    /// A camera's position.
    pub fn cam_xpos(&self, cam: usize) -> [f64; 3] {
        self.vec3(self.raw().cam_xpos, cam, self.ncam())
    }
    /// A camera's orientation, row-major.
    pub fn cam_xmat(&self, cam: usize) -> [f64; 9] {
        self.mat3(self.raw().cam_xmat, cam, self.ncam())
    }

    /// The geom pairs of the current contacts.
    pub fn contacts(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        let n = self.raw().ncon.max(0) as usize;
        // SAFETY: ncon contacts are valid.
        let all = unsafe { std::slice::from_raw_parts(self.raw().contact, n) };
        all.iter().map(|k| (k.geom1 as usize, k.geom2 as usize))
    }

    /// Position-dependent stages and velocities (mj_step1).
    pub fn step1(&mut self) {
        // SAFETY: valid model and data.
        unsafe { c::mj_step1(self.m(), self.ptr.as_ptr()) }
    }
    /// Forces, acceleration and integration (mj_step2).
    pub fn step2(&mut self) {
        // SAFETY: as above.
        unsafe { c::mj_step2(self.m(), self.ptr.as_ptr()) }
    }
    /// The whole forward pass (mj_forward).
    pub fn forward(&mut self) {
        // SAFETY: as above.
        unsafe { c::mj_forward(self.m(), self.ptr.as_ptr()) }
    }
    /// Back to the model's reference state (mj_resetData).
    pub fn reset(&mut self) {
        // SAFETY: as above.
        unsafe { c::mj_resetData(self.m(), self.ptr.as_ptr()) }
    }
    /// The full integration state (mjSTATE_INTEGRATION) into `out` (resized).
    pub fn get_state(&self, out: &mut Vec<f64>) {
        out.resize(self.model.state_size(), 0.0);
        // SAFETY: out holds state_size entries.
        unsafe {
            c::mj_getState(
                self.m(),
                self.ptr.as_ptr(),
                out.as_mut_ptr(),
                c::mjtState::mjSTATE_INTEGRATION as u32,
            )
        }
    }
    /// Sets the full integration state; false if `state` has the wrong length.
    pub fn set_state(&mut self, state: &[f64]) -> bool {
        if state.len() != self.model.state_size() {
            return false;
        }
        // SAFETY: state holds state_size entries.
        unsafe {
            c::mj_setState(
                self.m(),
                self.ptr.as_ptr(),
                state.as_ptr(),
                c::mjtState::mjSTATE_INTEGRATION as u32,
            )
        }
        true
    }
    /// The translational and rotational Jacobians (3 × nv each, row-major) of a site.
    pub fn jac_site(&self, site: usize, jacp: &mut [f64], jacr: &mut [f64]) {
        let nv = self.model.nv();
        assert!(site < self.nsite() && jacp.len() == 3 * nv && jacr.len() == 3 * nv);
        // SAFETY: buffers of 3·nv entries.
        unsafe {
            c::mj_jacSite(
                self.m(),
                self.ptr.as_ptr(),
                jacp.as_mut_ptr(),
                jacr.as_mut_ptr(),
                site as i32,
            )
        }
    }
    /// The joint-space inertia matrix, dense nv × nv row-major.
    pub fn full_m(&self, out: &mut [f64]) {
        let nv = self.model.nv();
        assert_eq!(out.len(), nv * nv);
        // SAFETY: out holds nv² entries; qM is the data's own.
        unsafe { c::mj_fullM(self.m(), out.as_mut_ptr(), self.raw().qM) }
    }
    /// Casts rays from `from` along each direction in `dirs` (3 per ray) and writes the first
    /// geom hit (−1 for none) of each, and its distance into `dist`. `groups[g]` enables geom
    /// group g; geoms of body `exclude` (if any) are ignored.
    pub fn rays(
        &mut self,
        from: [f64; 3],
        dirs: &[f64],
        groups: &[u8; 6],
        exclude: Option<usize>,
        hit: &mut Vec<i32>,
        dist: &mut Vec<f64>,
    ) {
        let n = dirs.len() / 3;
        hit.resize(n, -1);
        dist.resize(n, 0.0);
        if n == 0 {
            return;
        }
        // SAFETY: n rays of 3 entries, n outputs each.
        unsafe {
            c::mj_multiRay(
                self.m(),
                self.ptr.as_ptr(),
                from.as_ptr(),
                dirs.as_ptr(),
                groups.as_ptr(),
                1,
                exclude.map_or(-1, |b| b as i32),
                hit.as_mut_ptr(),
                dist.as_mut_ptr(),
                n as i32,
                100.0,
            )
        }
    }
}

//! The Stack family (`stack.md`): robosuite 1.5.2's Stack as the paper modifies it, simulated
//! on MuJoCo 3.3.7 with robosuite's own compiled model (`scripts/setup-stack` exports it) and
//! robosuite's Panda controller restated in Rust ([`osc`]).
//!
//! - 7-D action: arm pose deltas (±0.05 m, ±0.5 rad per unit) and the gripper (−1 open, +1
//!   close); 20 Hz over 25 physics substeps of 2 ms.
//! - 55-D observation from robosuite's named keys, read as robosuite reads them: joint and
//!   gripper values current, body and site poses as the last `mj_step1` left them.
//! - Outwardview: each step, a cube the outward camera cannot see ([`view`]) has its
//!   components (position, quaternion, gripper-to-cube, cube-to-cube) set to −2.
//! - The true state the simulated teacher judges ([`Truth`]): cube positions, robosuite's
//!   grasp test for each cube, and whether the cubes touch.

pub mod demo;
pub mod mj;
pub mod osc;
pub mod replay;
pub mod view;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use self::mj::{Data, MjError, Model, mjtObj};
use self::osc::{ARM, Osc};
use super::{Env, Outcome};
use crate::env::config::StackSpec;
pub use crate::env::cubes::{GraspRule, HALF, TABLE_TOP, Truth};

/// Observation length.
pub const OBS_DIM: usize = 55;
/// Action length.
pub const ACT_DIM: usize = 7;
/// Physics substeps per env step.
pub const SUBSTEPS: usize = 25;
/// What a hidden cube's components read.
pub const HIDDEN: f64 = -2.0;
/// The sha256 of the model `scripts/setup-stack` exports (asset paths relative to
/// robosuite's package, so it does not depend on where the venv is).
pub const MODEL_SHA256: &str = "025447631bdaca417f2934c0c98d0361c3a4d629d504c61a184da062245c9c3f";

/// The Panda's joints at reset before noise (robosuite's `init_qpos`).
const INIT_QPOS: [f64; ARM] = [
    0.0,
    std::f64::consts::PI / 16.0,
    0.0,
    -std::f64::consts::PI / 2.0 - std::f64::consts::PI / 3.0,
    0.0,
    std::f64::consts::PI - 0.2,
    std::f64::consts::PI / 4.0,
];
/// robosuite's default initialization noise: Gaussian, σ = 0.02 rad per joint.
const INIT_NOISE: f64 = 0.02;
/// The fingers' reset positions.
const FINGERS0: [f64; 2] = [0.020833, -0.020833];
/// Cubes are dropped from this height above resting on the table (robosuite's z_offset).
const DROP: f64 = 0.01;

/// Observation slices: (start, length) of the named keys the env and teacher use. The whole
/// layout: joint cos 0..7, sin 7..14, joint vel 14..21, eef pos 21..24, eef quat 24..28,
/// gripper qpos 28..30, gripper qvel 30..32, then the keys below.
pub mod keys {
    /// Cube A's position.
    pub const CUBE_A_POS: (usize, usize) = (32, 3);
    /// Cube A's quaternion (x, y, z, w).
    pub const CUBE_A_QUAT: (usize, usize) = (35, 4);
    /// Cube B's position.
    pub const CUBE_B_POS: (usize, usize) = (39, 3);
    /// Cube B's quaternion.
    pub const CUBE_B_QUAT: (usize, usize) = (42, 4);
    /// Cube A minus the gripper.
    pub const GRIPPER_TO_A: (usize, usize) = (46, 3);
    /// Cube B minus the gripper.
    pub const GRIPPER_TO_B: (usize, usize) = (49, 3);
    /// Cube B minus cube A.
    pub const A_TO_B: (usize, usize) = (52, 3);
    /// The end effector's position.
    pub const EEF_POS: (usize, usize) = crate::env::cubes::EEF_POS;
}

/// Where a Stack run finds the exported model: `ILG_STACK_MODEL`, else next to the MuJoCo
/// library `scripts/setup-stack` linked (`target/stack/stack_paper.mjb`).
pub fn default_model_path() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("ILG_STACK_MODEL") {
        return Some(PathBuf::from(p));
    }
    option_env!("ILG_STACK_LIB_DIR").map(|lib| Path::new(lib).join("..").join("stack_paper.mjb"))
}

/// robosuite's Python (`ILG_STACK_PYTHON`, else the venv `scripts/setup-stack` made), for
/// pictures: MuJoCo's offscreen renderer through `MUJOCO_GL` (egl or osmesa, whichever the
/// set-up found working, unless the environment says).
pub fn python() -> Option<(PathBuf, Vec<(String, String)>)> {
    let lib = option_env!("ILG_STACK_LIB_DIR").map(PathBuf::from);
    let py = std::env::var_os("ILG_STACK_PYTHON")
        .map(PathBuf::from)
        .or_else(|| lib.as_ref().map(|l| l.join("../../stack-venv/bin/python")))?;
    let mut env = Vec::new();
    if let Some(l) = &lib {
        env.push(("LD_LIBRARY_PATH".to_string(), l.display().to_string()));
    }
    if std::env::var_os("MUJOCO_GL").is_none() {
        let gl = lib
            .and_then(|l| std::fs::read_to_string(l.join("../gl")).ok())
            .map_or("egl".to_string(), |s| s.trim().to_string());
        env.push(("MUJOCO_GL".to_string(), gl));
    }
    Some((py, env))
}

/// The model and the ids the env reads, shared by all copies.
pub struct Scene {
    /// The compiled model.
    pub model: Arc<Model>,
    pub(crate) eef_site: usize,
    base_site: usize,
    eef_body: usize,
    /// Cube bodies, A then B.
    pub cube_body: [usize; 2],
    cube_geom: [usize; 2],
    pads: [usize; 2],
    camera: view::Camera,
}

impl Scene {
    /// Loads the model at `path` and checks it is the Stack scene.
    pub fn load(path: &Path) -> Result<Arc<Scene>, MjError> {
        let model = Model::load(path)?;
        let (nq, nv, nu) = (model.nq(), model.nv(), model.nu());
        if (nq, nv, nu) != (23, 21, 9) {
            return Err(MjError::Load {
                path: path.display().to_string(),
                reason: format!(
                    "{nq} positions, {nv} velocities, {nu} actuators; the Stack scene has 23, 21, 9"
                ),
            });
        }
        let site = |n| model.id(mjtObj::mjOBJ_SITE, n);
        let body = |n| model.id(mjtObj::mjOBJ_BODY, n);
        let geom = |n| model.id(mjtObj::mjOBJ_GEOM, n);
        let cam = model.id(mjtObj::mjOBJ_CAMERA, "outwardview")?;
        let mut d = Data::new(&model);
        d.forward();
        let camera =
            view::Camera::new(&d, cam, model.cam_fovy(cam)).map_err(|e| MjError::Load {
                path: path.display().to_string(),
                reason: e.to_string(),
            })?;
        let scene = Scene {
            eef_site: site("gripper0_right_grip_site")?,
            base_site: site("robot0_right_center")?,
            eef_body: body("robot0_right_hand")?,
            cube_body: [body("cubeA_main")?, body("cubeB_main")?],
            cube_geom: [geom("cubeA_g0")?, geom("cubeB_g0")?],
            pads: [
                geom("gripper0_right_finger1_pad_collision")?,
                geom("gripper0_right_finger2_pad_collision")?,
            ],
            camera,
            model,
        };
        Ok(Arc::new(scene))
    }

    /// Loads the model from [`default_model_path`].
    pub fn load_default() -> Result<Arc<Scene>, MjError> {
        let path = default_model_path().ok_or_else(|| MjError::Load {
            path: "(none)".into(),
            reason: "no Stack model: run scripts/setup-stack, or set ILG_STACK_MODEL".into(),
        })?;
        Scene::load(&path)
    }
}

/// A recorded Stack episode, for pictures: the qpos and the true state at every step
/// (step 0 the reset).
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct StackRollout {
    /// qpos per step.
    pub qpos: Vec<Vec<f64>>,
    /// The true state per step.
    #[serde(skip)]
    pub truth: Vec<Truth>,
}

/// One Stack env.
#[derive(Clone)]
pub struct StackEnv {
    scene: Arc<Scene>,
    spec: StackSpec,
    data: Data,
    osc: Osc,
    ctrl: Vec<f64>,
    rays: view::Rays,
    visible: [bool; 2],
}

impl StackEnv {
    /// An env of `scene` with the task file's settings.
    pub fn new(scene: Arc<Scene>, spec: StackSpec) -> Self {
        let data = Data::new(&scene.model);
        let osc = Osc::new(&scene.model, scene.eef_site, scene.base_site);
        StackEnv {
            ctrl: vec![0.0; scene.model.nu()],
            scene,
            spec,
            data,
            osc,
            rays: view::Rays::default(),
            visible: [true; 2],
        }
    }

    /// The task file's settings.
    pub fn spec(&self) -> &StackSpec {
        &self.spec
    }
    /// The scene.
    pub fn scene(&self) -> &Arc<Scene> {
        &self.scene
    }
    /// The simulation state.
    pub fn data(&self) -> &Data {
        &self.data
    }
    /// The controller.
    pub fn osc(&self) -> &Osc {
        &self.osc
    }
    /// Which cubes the outward camera saw at the last observation (both true without
    /// Outwardview).
    pub fn visible(&self) -> [bool; 2] {
        self.visible
    }

    /// Starts an episode from a recorded integration state and controller posture (replay).
    /// False if the state has the wrong length.
    pub fn reset_to(&mut self, state: &[f64], initial_joint: [f64; ARM], obs: &mut [f64]) -> bool {
        if !self.data.set_state(state) {
            return false;
        }
        let stale = self.stale_mass(&initial_joint);
        self.data.set_state(state);
        self.data.forward();
        self.osc.reset(initial_joint, stale);
        self.observe(obs);
        true
    }

    /// Puts the simulation at a recorded mid-episode state (positions, velocities, warm start)
    /// with the gripper state `grip`; the pose goal is set by the next step as always.
    pub fn resync(&mut self, qpos: &[f64], qvel: &[f64], warmstart: &[f64], grip: [f64; 2]) {
        self.data.qpos_mut().copy_from_slice(qpos);
        self.data.qvel_mut().copy_from_slice(qvel);
        self.data.qacc_warmstart_mut().copy_from_slice(warmstart);
        self.osc.set_grip(grip);
    }

    /// The arm block of the mass matrix with the arm at `arm` and everything else at qpos0.
    fn stale_mass(&mut self, arm: &[f64; ARM]) -> [f64; ARM * ARM] {
        self.data.reset();
        let q0 = self.scene.model.qpos0().to_vec();
        let q = self.data.qpos_mut();
        q.copy_from_slice(&q0);
        q[..ARM].copy_from_slice(arm);
        self.data.forward();
        self.osc.arm_mass(&self.data)
    }

    /// The cubes' x at reset: drawn uniform in (−x_range, x_range) until they are
    /// min_separation apart; A takes the smaller (nearer the robot).
    fn place(&self, rng: &mut ChaCha8Rng) -> [f64; 2] {
        let r = self.spec.x_range;
        loop {
            let (a, b) = (rng.random_range(-r..r), rng.random_range(-r..r));
            if (a - b).abs() >= self.spec.min_separation {
                return [a.min(b), a.max(b)];
            }
        }
    }

    /// One env step without writing an observation (the demonstrator and benchmarks).
    pub fn advance(&mut self, action: &[f64]) {
        self.advance_with(action, |_, _| {});
    }

    /// [`StackEnv::advance`], showing `seen` each substep's controls.
    pub fn advance_with(&mut self, action: &[f64], mut seen: impl FnMut(usize, &[f64])) {
        let mut a = [0.0; ACT_DIM];
        for (x, &y) in a.iter_mut().zip(action) {
            *x = if y.is_finite() { y } else { 0.0 };
        }
        for k in 0..SUBSTEPS {
            self.data.step1();
            if k == 0 {
                self.osc.set_goal(&self.data, &a);
            }
            self.osc.control(&self.data, &mut self.ctrl);
            seen(k, &self.ctrl);
            self.data.ctrl_mut().copy_from_slice(&self.ctrl);
            self.data.step2();
        }
    }

    /// Physics alone: one substep per `nu` controls of `ctrl` (mj_step1, controls, mj_step2),
    /// no controller (the floor `bench/stack` measures).
    pub fn physics_substeps(&mut self, ctrl: &[f64]) {
        for c in ctrl.chunks_exact(self.ctrl.len()) {
            self.data.step1();
            self.data.ctrl_mut().copy_from_slice(c);
            self.data.step2();
        }
    }

    /// Which cubes the outward camera sees with the scene at `qpos` (positions computed by
    /// mj_forward, as a render from qpos would): the occlusion test's check.
    pub fn sees_at(&mut self, qpos: &[f64]) -> [bool; 2] {
        let mut d = self.data.clone();
        d.qpos_mut().copy_from_slice(qpos);
        d.forward();
        let s = self.scene.clone();
        let rays = &mut self.rays;
        std::array::from_fn(|c| {
            s.camera
                .sees(&mut d, s.cube_geom[c], [HALF; 3], s.cube_body[c], rays)
        })
    }

    /// Runs `steps` steps from `reset(seed)` with actions from `act(t, obs, action)` and
    /// records qpos and the true state at each.
    pub fn record(
        &mut self,
        seed: u64,
        steps: usize,
        mut act: impl FnMut(usize, &StackEnv, &[f64], &mut [f64]),
    ) -> StackRollout {
        let mut obs = vec![0.0; OBS_DIM];
        let mut a = vec![0.0; ACT_DIM];
        self.reset(seed, &mut obs);
        let mut r = StackRollout::default();
        for t in 0..=steps {
            r.qpos.push(self.data.qpos().to_vec());
            r.truth.push(self.true_state());
            if t < steps {
                act(t, self, &obs, &mut a);
                self.step(&a, &mut obs);
            }
        }
        r
    }

    /// [`StackEnv::record`] of the scripted demonstrator (the one the settings name) putting
    /// cube `top` on the other, its plan and ±0.1 action noise drawn from `seed`.
    pub fn record_demo(&mut self, seed: u64, top: usize, steps: usize) -> StackRollout {
        let (mut script, mut rng) = demo::start(self, top, seed);
        self.record(seed, steps, |_, env, _, a| {
            a.copy_from_slice(&demo::noisy(&script.act(env), 0.1, &mut rng));
        })
    }

    /// The unmasked 55-D observation.
    pub fn observe_raw(&self, obs: &mut [f64]) {
        let d = &self.data;
        let q = d.qpos();
        let v = d.qvel();
        for i in 0..ARM {
            obs[i] = q[i].cos();
            obs[7 + i] = q[i].sin();
            obs[14 + i] = v[i];
        }
        let eef = d.site_xpos(self.scene.eef_site);
        obs[21..24].copy_from_slice(&eef);
        let xyzw = |w: [f64; 4]| [w[1], w[2], w[3], w[0]];
        obs[24..28].copy_from_slice(&xyzw(d.xquat(self.scene.eef_body)));
        obs[28..30].copy_from_slice(&q[7..9]);
        obs[30..32].copy_from_slice(&v[7..9]);
        let a = d.xpos(self.scene.cube_body[0]);
        let b = d.xpos(self.scene.cube_body[1]);
        obs[32..35].copy_from_slice(&a);
        obs[35..39].copy_from_slice(&xyzw(d.xquat(self.scene.cube_body[0])));
        obs[39..42].copy_from_slice(&b);
        obs[42..46].copy_from_slice(&xyzw(d.xquat(self.scene.cube_body[1])));
        for i in 0..3 {
            obs[46 + i] = a[i] - eef[i];
            obs[49 + i] = b[i] - eef[i];
            obs[52 + i] = b[i] - a[i];
        }
    }

    /// The observation the learner sees: unmasked, then each cube the outward camera cannot
    /// see set to −2 (Outwardview only).
    fn observe(&mut self, obs: &mut [f64]) {
        self.observe_raw(obs);
        if !self.spec.outward_view {
            self.visible = [true; 2];
            return;
        }
        let s = self.scene.clone();
        let rays = &mut self.rays;
        for c in 0..2 {
            self.visible[c] = s.camera.sees(
                &mut self.data,
                s.cube_geom[c],
                [HALF; 3],
                s.cube_body[c],
                rays,
            );
        }
        mask(obs, self.visible);
    }

    /// The teacher's true state now.
    pub fn true_state(&self) -> Truth {
        self.truth_of(&self.data)
    }

    /// The true state and the end effector's position with the scene at `qpos` (positions and
    /// contacts computed by mj_forward, as robosuite's reward after setting qpos would read
    /// them).
    pub fn truth_at(&self, qpos: &[f64]) -> (Truth, [f64; 3]) {
        let mut d = self.data.clone();
        d.qpos_mut().copy_from_slice(qpos);
        d.forward();
        (self.truth_of(&d), d.site_xpos(self.scene.eef_site))
    }

    fn truth_of(&self, d: &Data) -> Truth {
        let s = &self.scene;
        let mut pad = [[false; 2]; 2];
        let mut touching = false;
        for (g1, g2) in d.contacts() {
            for (x, y) in [(g1, g2), (g2, g1)] {
                for (touch, &cube) in pad.iter_mut().zip(&s.cube_geom) {
                    if y == cube {
                        for (t, &p) in touch.iter_mut().zip(&s.pads) {
                            *t |= x == p;
                        }
                    }
                }
            }
            let [a, b] = s.cube_geom;
            touching |= (g1, g2) == (a, b) || (g1, g2) == (b, a);
        }
        Truth {
            cube: [d.xpos(s.cube_body[0]), d.xpos(s.cube_body[1])],
            grasped: [pad[0][0] && pad[0][1], pad[1][0] && pad[1][1]],
            touching,
        }
    }
}

/// Sets every component of each unseen cube to [`HIDDEN`]; cube-to-cube if either is unseen.
pub fn mask(obs: &mut [f64], visible: [bool; 2]) {
    let hide = |obs: &mut [f64], (s, n): (usize, usize)| obs[s..s + n].fill(HIDDEN);
    if !visible[0] {
        hide(obs, keys::CUBE_A_POS);
        hide(obs, keys::CUBE_A_QUAT);
        hide(obs, keys::GRIPPER_TO_A);
    }
    if !visible[1] {
        hide(obs, keys::CUBE_B_POS);
        hide(obs, keys::CUBE_B_QUAT);
        hide(obs, keys::GRIPPER_TO_B);
    }
    if !(visible[0] && visible[1]) {
        hide(obs, keys::A_TO_B);
    }
}

impl Env for StackEnv {
    fn obs_dim(&self) -> usize {
        OBS_DIM
    }
    fn act_dim(&self) -> usize {
        ACT_DIM
    }
    fn reset(&mut self, seed: u64, obs: &mut [f64]) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let arm: [f64; ARM] = std::array::from_fn(|i| {
            let z: f64 = StandardNormal.sample(&mut rng);
            INIT_QPOS[i] + INIT_NOISE * z
        });
        let stale = self.stale_mass(&arm);
        let xs = self.place(&mut rng);
        self.data.reset();
        let q0 = self.scene.model.qpos0().to_vec();
        let q = self.data.qpos_mut();
        q.copy_from_slice(&q0);
        q[..ARM].copy_from_slice(&arm);
        q[7..9].copy_from_slice(&FINGERS0);
        for (c, x) in xs.iter().enumerate() {
            let yaw: f64 = if self.spec.yaw_range > 0.0 {
                rng.random_range(0.0..self.spec.yaw_range)
            } else {
                0.0
            };
            let at = 9 + 7 * c;
            q[at..at + 7].copy_from_slice(&[
                *x,
                0.0,
                TABLE_TOP + DROP + HALF,
                (yaw / 2.0).cos(),
                0.0,
                0.0,
                (yaw / 2.0).sin(),
            ]);
        }
        self.data.forward();
        self.osc.reset(arm, stale);
        self.observe(obs);
    }
    fn step(&mut self, action: &[f64], obs: &mut [f64]) -> Outcome {
        self.advance(action);
        self.observe(obs);
        Outcome::default()
    }
    fn truth_dim(&self) -> usize {
        Truth::DIM
    }
    fn truth(&self, out: &mut [f64]) {
        self.true_state().write(out);
    }
}

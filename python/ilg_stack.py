"""ilg's Stack model exporter, renderer and robosuite peer (robosuite 1.5.2, mujoco 3.3.7).

The paper's Stack family (ILG-Learn App. E.1) is robosuite's Stack with
  * both cubes 0.04 m on a side,
  * both cubes on the table centreline (y = 0): x_A, x_B drawn U(-0.2, 0.2) until they are
    at least 0.05 apart, A the nearer to the robot (smaller x); robosuite's random yaw and
    its 0.01 m drop are kept,
  * a camera "outwardview" on the robot's side of the table at cube height looking along +x.
ilg simulates it in Rust on MuJoCo; this file only builds robosuite's model of it once and
hands it over as a compiled model (.mjb), renders frames from recorded states, and steps
robosuite itself for `bench/stack`.

  python ilg_stack.py export OUT.mjb     the compiled model, with asset paths made relative
                                          to robosuite's package so the file (and its sha256)
                                          does not depend on where the venv lives
  python ilg_stack.py render MODEL.mjb STATES.json OUT_DIR [--width W --height H --camera C]
                                          one PNG per recorded qpos (MUJOCO_GL=egl or osmesa)
  python ilg_stack.py segment MODEL.mjb STATES.json OUT.json
                                          per state: does the outward camera's segmentation
                                          render show a pixel of cube A / cube B
  python ilg_stack.py bench ACTIONS.f64 STEPS [--outward]
                                          robosuite's own Stack stepping the given actions,
                                          soft reset every 80 steps; prints JSON
"""

import json
import logging
import os
import sys

import numpy as np

TABLE_TOP = 0.8
HALF = 0.02
CAMERA = "outwardview"
CAMERA_POS = (-0.45, 0.0, TABLE_TOP + 0.02)
CAMERA_QUAT = (0.5, 0.5, -0.5, -0.5)  # w x y z: the camera's -z looks along world +x


def stack_class():
    """robosuite's Stack with the paper's cubes, placement and camera."""
    logging.disable(logging.WARNING)
    from robosuite.environments.manipulation.stack import Stack
    from robosuite.models.arenas import TableArena
    from robosuite.models.objects import BoxObject
    from robosuite.models.tasks import ManipulationTask
    from robosuite.utils.mjcf_utils import CustomMaterial
    from robosuite.utils.placement_samplers import UniformRandomSampler

    class Centreline(UniformRandomSampler):
        def sample(self, fixtures=None, reference=None, on_top=True):
            while True:
                x = self.rng.uniform(-0.2, 0.2, size=2)
                if abs(x[0] - x[1]) >= 0.05:
                    break
            placed = {}
            for obj, xi in zip(self.mujoco_objects, sorted(x)):
                z = self.reference_pos[2] + self.z_offset - obj.bottom_offset[-1]
                pos = (xi + self.reference_pos[0], self.reference_pos[1], z)
                placed[obj.name] = (pos, self._sample_quat(), obj)
            return placed

    class PaperStack(Stack):
        def _load_model(self):
            super()._load_model()
            arena = TableArena(table_full_size=self.table_full_size,
                               table_friction=self.table_friction, table_offset=self.table_offset)
            arena.set_origin([0, 0, 0])
            arena.set_camera(CAMERA, CAMERA_POS, CAMERA_QUAT, camera_attribs={"fovy": "45"})
            tex = {"type": "cube"}
            mat = {"texrepeat": "1 1", "specular": "0.4", "shininess": "0.1"}
            cubes = []
            for name, colour, wood, tex_name in (("cubeA", [1, 0, 0, 1], "WoodRed", "redwood"),
                                                 ("cubeB", [0, 1, 0, 1], "WoodGreen", "greenwood")):
                material = CustomMaterial(texture=wood, tex_name=tex_name, mat_name=f"{tex_name}_mat",
                                          tex_attrib=tex, mat_attrib=mat)
                cubes.append(BoxObject(name=name, size_min=[HALF] * 3, size_max=[HALF] * 3,
                                       rgba=colour, material=material))
            self.cubeA, self.cubeB = cubes
            self.placement_initializer = Centreline(
                name="ObjectSampler", mujoco_objects=cubes, x_range=[-0.2, 0.2], y_range=[0, 0],
                rotation=None, ensure_object_boundary_in_range=False, ensure_valid_placement=False,
                reference_pos=self.table_offset, z_offset=0.01, rng=self.rng)
            self.model = ManipulationTask(mujoco_arena=arena,
                                          mujoco_robots=[r.robot_model for r in self.robots],
                                          mujoco_objects=cubes)

    return PaperStack


def make_env(seed=None, horizon=80):
    from robosuite.controllers import load_composite_controller_config
    controller = load_composite_controller_config(controller="BASIC", robot="Panda")
    return stack_class()(robots="Panda", controller_configs=controller, use_camera_obs=False,
                         has_renderer=False, has_offscreen_renderer=False, reward_shaping=True,
                         control_freq=20, horizon=horizon, ignore_done=True, hard_reset=False,
                         seed=seed)


def export(out):
    """Compiles robosuite's XML of the scene with every asset read from memory under a name
    relative to robosuite's package directory: the model equals robosuite's own but names no
    absolute path."""
    import mujoco
    import robosuite
    env = make_env(seed=0)
    xml = env.model.get_xml()  # the MJCF robosuite compiles, through its own processors
    for processor in env._xml_processors:
        xml = processor(xml)
    root = os.path.dirname(os.path.dirname(robosuite.__file__))
    assets = {}
    prefix = root + os.sep

    def relative(path):
        name = os.path.relpath(path, root)
        if name not in assets:
            with open(path, "rb") as f:
                assets[name] = f.read()
        return name

    import re
    xml = re.sub(r'file="([^"]+)"',
                 lambda m: f'file="{relative(m.group(1))}"' if m.group(1).startswith(prefix)
                 else m.group(0), xml)
    model = mujoco.MjModel.from_xml_string(xml, assets)
    reference = env.sim.model._model
    for field in ("nq", "nv", "nu", "nbody", "ngeom", "nsite", "ncam", "nmesh", "nmeshvert"):
        if getattr(model, field) != getattr(reference, field):
            sys.exit(f"export: {field} differs from robosuite's model")
    for field in ("body_mass", "body_inertia", "geom_size", "geom_friction", "qpos0", "dof_damping",
                  "actuator_gainprm", "actuator_ctrlrange", "mesh_vert", "cam_pos", "cam_quat"):
        if not np.array_equal(getattr(model, field), getattr(reference, field)):
            sys.exit(f"export: {field} differs from robosuite's model")
    tmp = out + ".tmp"
    mujoco.mj_saveModel(model, tmp, None)
    os.replace(tmp, out)


def load_states(path):
    with open(path) as f:
        return json.load(f)


def render(model_path, states_path, out_dir, width=320, height=240, camera="frontview"):
    """One PNG per entry of states["qpos"]: positions only, through mj_forward."""
    import mujoco
    from PIL import Image
    model = mujoco.MjModel.from_binary_path(model_path)
    data = mujoco.MjData(model)
    states = load_states(states_path)
    os.makedirs(out_dir, exist_ok=True)
    with mujoco.Renderer(model, height=height, width=width) as renderer:
        for k, qpos in enumerate(states["qpos"]):
            data.qpos[:] = qpos
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=camera)
            Image.fromarray(renderer.render()).save(os.path.join(out_dir, f"frame{k:04}.png"))


def segment(model_path, states_path, out_path, size=84):
    """Per recorded qpos: which cubes have a pixel in the outward camera's segmentation."""
    import mujoco
    model = mujoco.MjModel.from_binary_path(model_path)
    data = mujoco.MjData(model)
    states = load_states(states_path)
    geoms = {c: {g for g in range(model.ngeom)
                 if model.geom_bodyid[g] == mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"cube{c}_main")}
             for c in "AB"}
    seen = []
    with mujoco.Renderer(model, height=size, width=size) as renderer:
        renderer.enable_segmentation_rendering()
        for qpos in states["qpos"]:
            data.qpos[:] = qpos
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=CAMERA)
            seg = renderer.render()
            ids = set(np.unique(seg[..., 0][seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)]).tolist())
            seen.append([bool(ids & geoms["A"]), bool(ids & geoms["B"])])
    with open(out_path, "w") as f:
        json.dump({"size": size, "visible": seen}, f)


def bench(actions_path, steps, outward):
    """robosuite stepping `steps` of the given actions (7 per step), soft reset every 80 steps,
    and, with `outward`, the occlusion check the paper's Outwardview needs, as robosuite would
    do it (a segmentation render of the outward camera each step)."""
    import time
    actions = np.fromfile(actions_path, dtype="<f8").reshape(-1, 7)
    env = make_env(seed=0)
    renderer = None
    if outward:
        import mujoco
        renderer = mujoco.Renderer(env.sim.model._model, height=84, width=84)
        renderer.enable_segmentation_rendering()
    env.reset()
    start = time.perf_counter()
    for t in range(steps):
        if t and t % 80 == 0:
            env.reset()
        env.step(actions[t % len(actions)])
        if renderer is not None:
            renderer.update_scene(env.sim.data._data, camera=CAMERA)
            renderer.render()
    seconds = time.perf_counter() - start
    print(json.dumps({"steps": steps, "seconds": seconds}))


def main(argv):
    if len(argv) >= 2 and argv[0] == "export":
        export(argv[1])
    elif len(argv) >= 4 and argv[0] == "render":
        opts = dict(zip(argv[4::2], argv[5::2]))
        render(argv[1], argv[2], argv[3], int(opts.get("--width", 320)), int(opts.get("--height", 240)),
               opts.get("--camera", "frontview"))
    elif len(argv) >= 4 and argv[0] == "segment":
        segment(argv[1], argv[2], argv[3])
    elif len(argv) >= 3 and argv[0] == "bench":
        bench(argv[1], int(argv[2]), "--outward" in argv[3:])
    else:
        sys.exit(__doc__)


if __name__ == "__main__":
    main(sys.argv[1:])

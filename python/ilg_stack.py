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
  python ilg_stack.py strip MODEL.mjb STATES.json OUT.png
                                          a strip of frames: STATES holds "qpos" (all steps),
                                          "frames" (which steps) and "labels" (one per frame)
  python ilg_stack.py segment STATES.json OUT.json
                                          per recorded qpos: does robosuite's segmentation
                                          render of the outward camera show cube A / cube B
  python ilg_stack.py staged STATES.json OUT.json
                                          per recorded qpos: robosuite's own staged_rewards()
                                          (reach, lift, stack) with the scene there (HRM's
                                          dense rewards are checked against them)
  python ilg_stack.py resets N OUT.json   N soft resets of robosuite's env: cube x and yaw, arm
                                          joints (for the reset-distribution test)
  python ilg_stack.py bench STEPS [--outward]
                                          robosuite's own Stack under the scripted
                                          demonstrator, soft reset every 80 steps; JSON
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


def make_env(seed=None, horizon=80, offscreen=False):
    from robosuite.controllers import load_composite_controller_config
    controller = load_composite_controller_config(controller="BASIC", robot="Panda")
    return stack_class()(robots="Panda", controller_configs=controller, use_camera_obs=False,
                         has_renderer=False, has_offscreen_renderer=offscreen, reward_shaping=True,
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


def visual_only():
    """robosuite's offscreen rendering options: collision geoms (group 0) hidden."""
    import mujoco
    option = mujoco.MjvOption()
    option.geomgroup[0] = 0
    return option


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
            renderer.update_scene(data, camera=camera, scene_option=visual_only())
            Image.fromarray(renderer.render()).save(os.path.join(out_dir, f"frame{k:04}.png"))


def strip(model_path, states_path, out_path, width=240, height=200):
    """The chosen steps side by side, each from the front camera and from the outward camera
    below it, labelled with the step and the landmarks that hold there."""
    import mujoco
    from PIL import Image, ImageDraw
    model = mujoco.MjModel.from_binary_path(model_path)
    data = mujoco.MjData(model)
    states = load_states(states_path)
    frames, labels = states["frames"], states["labels"]
    sheet = Image.new("RGB", (width * len(frames), 2 * height + 34), "white")
    draw = ImageDraw.Draw(sheet)
    option = visual_only()
    with mujoco.Renderer(model, height=height, width=width) as renderer:
        for k, step in enumerate(frames):
            data.qpos[:] = states["qpos"][step]
            mujoco.mj_forward(model, data)
            for row, camera in enumerate(("frontview", CAMERA)):
                renderer.update_scene(data, camera=camera, scene_option=option)
                sheet.paste(Image.fromarray(renderer.render()), (k * width, 34 + row * height))
            draw.text((k * width + 4, 2), f"step {step}", fill="black")
            draw.text((k * width + 4, 17), labels[k], fill="black")
    draw.text((4, 34 + height + 2), "outward camera", fill="white")
    tmp = out_path + ".tmp.png"
    sheet.save(tmp)
    os.replace(tmp, out_path)


def segment(states_path, out_path, size=84):
    """Per recorded qpos: which cubes have a pixel in robosuite's own segmentation render of the
    outward camera (its offscreen renderer: visual geoms, collision meshes hidden)."""
    import mujoco
    env = make_env(seed=0, offscreen=True)
    sim = env.sim
    cube_geoms = {c: {g for g in range(sim.model.ngeom)
                      if sim.model.geom_bodyid[g] == sim.model.body_name2id(f"cube{c}_main")}
                  for c in "AB"}
    seen = []
    for qpos in load_states(states_path)["qpos"]:
        sim.data.qpos[:] = qpos
        sim.forward()
        seg = sim.render(width=size, height=size, camera_name=CAMERA, segmentation=True)
        geoms = set(seg[..., 1][seg[..., 0] == int(mujoco.mjtObj.mjOBJ_GEOM)].tolist())
        seen.append([bool(geoms & cube_geoms["A"]), bool(geoms & cube_geoms["B"])])
    with open(out_path, "w") as f:
        json.dump({"size": size, "visible": seen}, f)


def staged(states_path, out_path):
    """Per recorded qpos: robosuite's Stack.staged_rewards() after mj_forward there."""
    env = make_env(seed=0)
    sim = env.sim
    rows = []
    for qpos in load_states(states_path)["qpos"]:
        sim.data.qpos[:] = qpos
        sim.forward()
        rows.append([float(r) for r in env.staged_rewards()])
    with open(out_path, "w") as f:
        json.dump({"staged": rows}, f)


def resets(n, out_path):
    """The reset distribution robosuite draws: per reset the cubes' x, their yaw, and the arm's
    joints (init_qpos + noise)."""
    env = make_env(seed=12345)
    rows = []
    for _ in range(n):
        env.reset()
        q = np.array(env.sim.data.qpos)
        yaw = [float(2 * np.arctan2(q[i + 6], q[i + 3]) % (2 * np.pi)) for i in (9, 16)]
        rows.append({"x": [float(q[9]), float(q[16])], "yaw": yaw, "arm": q[:7].tolist()})
    with open(out_path, "w") as f:
        json.dump(rows, f)


class Script:
    """The scripted pick-and-place of ilg's demonstrator (crates/ilg/src/env/stack/demo.rs):
    above the top cube, down, close, lift, over the other cube, down, release."""

    def __init__(self, top):
        self.top, self.phase, self.t = top, 0, 0

    def act(self, env):
        d = env.sim.data
        eef = np.array(d.site_xpos[env.robots[0].eef_site_id["right"]])
        ids = (env.cubeA_body_id, env.cubeB_body_id)
        top, bottom = np.array(d.body_xpos[ids[self.top]]), np.array(d.body_xpos[ids[1 - self.top]])
        targets = [(top + [0, 0, 0.08], -1.0), (top, -1.0), (top, 1.0),
                   (np.r_[top[:2], TABLE_TOP + 0.15], 1.0), (bottom + [0, 0, 0.09], 1.0),
                   (bottom + [0, 0, 0.045], 1.0), (eef + [0, 0, 0.02], -1.0)]
        target, grip = targets[self.phase]
        delta = target - eef
        act = np.zeros(7)
        act[:3] = np.clip(delta / 0.05 * 1.5, -1, 1)
        act[6] = grip
        self.t += 1
        dist = np.linalg.norm(delta)
        nxt = {0: dist < 0.01, 4: dist < 0.01, 1: dist < 0.008, 5: dist < 0.008,
               2: self.t > 8, 3: delta[2] < 0.01}.get(self.phase, False)
        if nxt or self.t > 60:
            self.phase, self.t = min(self.phase + 1, 6), 0
        return act


def bench(steps, outward):
    """robosuite stepping its Stack under the scripted demonstrator (uniform ±0.1 action noise),
    soft reset every 80 steps; with `outward`, the occlusion check the paper's Outwardview needs
    done as robosuite would: a segmentation render of the outward camera (84 x 84) each step."""
    import time
    rng = np.random.default_rng(7)
    env = make_env(seed=0, offscreen=outward)
    start = time.perf_counter()
    for t in range(steps):
        if t % 80 == 0:
            env.reset()
            script = Script(0)
        a = script.act(env)
        a[:6] = np.clip(a[:6] + rng.uniform(-0.1, 0.1, 6), -1, 1)
        env.step(a)
        if outward:
            env.sim.render(width=84, height=84, camera_name=CAMERA, segmentation=True)
    seconds = time.perf_counter() - start
    print(json.dumps({"steps": steps, "seconds": seconds}))


def main(argv):
    if len(argv) >= 2 and argv[0] == "export":
        export(argv[1])
    elif len(argv) >= 4 and argv[0] == "render":
        opts = dict(zip(argv[4::2], argv[5::2]))
        render(argv[1], argv[2], argv[3], int(opts.get("--width", 320)), int(opts.get("--height", 240)),
               opts.get("--camera", "frontview"))
    elif len(argv) >= 4 and argv[0] == "strip":
        strip(argv[1], argv[2], argv[3])
    elif len(argv) >= 3 and argv[0] == "segment":
        segment(argv[1], argv[2])
    elif len(argv) >= 3 and argv[0] == "staged":
        staged(argv[1], argv[2])
    elif len(argv) >= 3 and argv[0] == "resets":
        resets(int(argv[1]), argv[2])
    elif len(argv) >= 2 and argv[0] == "bench":
        bench(int(argv[1]), "--outward" in argv[2:])
    else:
        sys.exit(__doc__)


if __name__ == "__main__":
    main(sys.argv[1:])

"""Native Meta-world side of the reference harness (runs in its own venv).

This script imports Farama ``metaworld`` 3.1.1 (which pins mujoco 3.3.0), so
it runs in the venv that ``setup.sh`` makes, never in the project's. It talks
to the project side (``compare.py``) through ``.npz`` files and, for the
closed-loop expert on our tasks, through a pipe.

Commands:
  record TASK OUT.npz [--resets R] [--steps T] [--seed S] [--vectors V.npy]
      R matched resets (task vectors drawn by the task's rule, or the rows
      of V); for each, the
      v3 expert's closed-loop actions and a smooth random action sequence,
      T steps each, with the native trajectory of every sequence: hand
      (obs[0:3]), gripper opening (obs[3]), object block (obs[4:18]), reward
      and success, at steps 0..T.
  expert TASK OUT.npz --vectors V.npy [--steps T] [--multiccd]
      The expert, closed-loop, on the given task vectors: success, rewards
      and frames of each episode (goal visible, as the
      experts need). ``--multiccd`` turns on MuJoCo's multi-point convex
      collisions, so that two flat faces of cylinders (hammer's head discs
      and the nail's head) meet in several points instead of one.
  serve TASK
      Reads batches of observations on stdin and writes the expert's actions
      for each on stdout (each array framed as an 8-byte length and its
      ``.npy`` bytes), until stdin closes.
  speed TASK [--steps N]
      Env steps/s of the native task with uniform random actions, process
      CPU time, resets excluded (one core).
  settle TASK OUT.npz [--steps N]
      After the reset, N steps of zero hand actions (gripper open): the tcp's
      offset from the mocap at steps 0..N, (N + 1, 3), in metres.
  reach OUT.npz --steps N
      The arm's reach: every contact off, the mocap walked from the hand's
      start at 1 cm per env step to each point of ``REACH_GRID`` and held
      (N env steps in all); the points and the tcp there.
  arm [TASK]
      The Sawyer arm's kinematic chain from the compiled model, as the rows
      of ``mrn_jax/envs/metaworld/arm.py``'s ``ARM_BODIES``: every body from
      the arm's base down to ``hand`` and every side body of 1 g or more
      (the gripper below ``hand`` is ours),
      with pose, inertia and joint (axis z, range, damping, armature).
  gripper OUT.json
      The gripper's colliders and every task's contact surfaces: for each
      finger geom its box size and centre in the hand's frame, and for each
      collider class (finger geoms, the gripper base, the table, each task's
      object bodies) condim, friction, solref, solimp and margin.
  transfer TASK POLICY.npz OUT.npz --vectors V.npy [--reset_steps N]
      [--weld_timeconst T]
      A deterministic MLP policy (``policy_export.save_actor``'s file) on the
      given task vectors, goal hidden (the paper's setting): return and
      success. The two options perturb the native task for
      ``compare.py sensitivity``: N iterations of the hand reset (Meta-world:
      50) and the time constant of the mocap weld (Meta-world: 0.02 s).
"""

from __future__ import annotations

import argparse
import sys
import warnings

import mujoco
import numpy as np

import framing
import policy_export  # its NumPy forward pass imports no JAX

warnings.filterwarnings("ignore")

from metaworld import policies as mw_policies  # noqa: E402
from metaworld.env_dict import (ALL_V3_ENVIRONMENTS_GOAL_HIDDEN,  # noqa: E402
                                ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE)

EXPERTS = {
    "button-press": mw_policies.SawyerButtonPressV3Policy,
    "window-open": mw_policies.SawyerWindowOpenV3Policy,
    "door-open": mw_policies.SawyerDoorOpenV3Policy,
    "drawer-open": mw_policies.SawyerDrawerOpenV3Policy,
    "sweep-into": mw_policies.SawyerSweepIntoV3Policy,
    "hammer": mw_policies.SawyerHammerV3Policy,
}
EPISODE = 500  # max_path_length


def make_env(task: str, goal_observable: bool = True):
  table = (ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE if goal_observable
           else ALL_V3_ENVIRONMENTS_GOAL_HIDDEN)
  suffix = "goal-observable" if goal_observable else "goal-hidden"
  return table[f"{task}-v3-{suffix}"](seed=0)


def reset_to(env, vector) -> np.ndarray:
  """Resets ``env`` with ``rand_vec = vector`` (Meta-world's frozen vector)."""
  env._last_rand_vec = np.asarray(vector, np.float64)  # pylint: disable=protected-access
  env._freeze_rand_vec = True  # pylint: disable=protected-access
  obs, _ = env.reset()
  return obs


def draw_vectors(env, task: str, count: int, rng) -> np.ndarray:
  """Task vectors by the task's own rule (sweep-into redraws near the hole)."""
  space = env._random_reset_space  # pylint: disable=protected-access
  out = []
  while len(out) < count:
    v = rng.uniform(space.low, space.high)
    if task == "sweep-into" and np.linalg.norm(v[:2] - np.array([0.0, 0.84])) < 0.15:
      continue
    out.append(v)
  return np.asarray(out)


def smooth_random_actions(rng, steps: int) -> np.ndarray:
  """A low-pass filtered uniform sequence in [-1, 1] (time constant ~10)."""
  noise = rng.uniform(-1.0, 1.0, (steps, 4))
  out = np.zeros_like(noise)
  level = rng.uniform(-1.0, 1.0, 4)
  for t in range(steps):
    level = 0.9 * level + 0.1 * 3.0 * noise[t]
    out[t] = np.clip(level, -1.0, 1.0)
  return out.astype(np.float32)


def rollout(env, vector, actions=None, policy=None, steps: int = 200):
  """One episode from ``vector``: fixed ``actions`` or a closed-loop policy."""
  obs = reset_to(env, vector)
  obs_seq, rewards, success, taken = [obs[:18].copy()], [0.0], [0.0], []
  for t in range(steps):
    a = (np.clip(policy.get_action(obs), -1, 1).astype(np.float32)
         if policy is not None else actions[t])
    obs, r, _, _, info = env.step(a)
    taken.append(a)
    obs_seq.append(obs[:18].copy())
    rewards.append(float(r))
    success.append(float(info["success"]))
  return (np.asarray(taken, np.float32), np.asarray(obs_seq, np.float32),
          np.asarray(rewards, np.float32), np.asarray(success, np.float32))


def record(task, out, resets, steps, seed, vectors=None):
  env = make_env(task)
  rng = np.random.default_rng(seed)
  if vectors is None:
    vectors = draw_vectors(env, task, resets, rng)
  resets = len(vectors)
  policy = EXPERTS[task]()
  result = {"task_vectors": vectors}
  for kind in ("expert", "random"):
    seqs = [rollout(env, v, policy=policy if kind == "expert" else None,
                    actions=None if kind == "expert"
                    else smooth_random_actions(rng, steps), steps=steps)
            for v in vectors]
    for i, name in enumerate(("actions", "frames", "reward", "success")):
      result[f"{kind}_{name}"] = np.stack([s[i] for s in seqs])
  np.savez_compressed(out, **result)
  print(f"{task}: {resets} resets x {steps} steps -> {out}", flush=True)


def expert(task, out, vectors, steps, multiccd=False):
  env = make_env(task)
  if multiccd:
    env.model.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_MULTICCD
  policy = EXPERTS[task]()
  runs = [rollout(env, v, policy=policy, steps=steps) for v in vectors]
  np.savez_compressed(out, success=np.array([r[3].max() for r in runs]),
                      rewards=np.stack([r[2][1:] for r in runs]),
                      frames=np.stack([r[1] for r in runs]))


def serve(task):
  policy = EXPERTS[task]()
  while (obs := framing.read_array(sys.stdin.buffer)) is not None:
    framing.write_array(sys.stdout.buffer, np.stack([
        np.clip(policy.get_action(o.astype(np.float64)), -1, 1)
        for o in obs]).astype(np.float32))


class _Policy:
  """A NumPy ``obs -> action`` in the experts' ``get_action`` form."""

  def __init__(self, act):
    self.get_action = act


def perturb(env, reset_steps=None, weld_timeconst=None):
  """Changes the native task: the hand reset's iterations, the weld's
  time constant (the mocap weld is the model's one weld constraint)."""
  if reset_steps is not None:
    reset_hand = env._reset_hand  # pylint: disable=protected-access
    env._reset_hand = lambda steps=50: reset_hand(steps=reset_steps)  # pylint: disable=protected-access
  if weld_timeconst is not None:
    welds = np.flatnonzero(env.model.eq_type == mujoco.mjtEq.mjEQ_WELD)
    assert len(welds) == 1, welds
    env.model.eq_solref[welds[0], 0] = weld_timeconst


def transfer(task, policy_path, out, vectors, reset_steps=None,
             weld_timeconst=None):
  env = make_env(task, goal_observable=False)
  perturb(env, reset_steps, weld_timeconst)
  policy = _Policy(policy_export.numpy_policy(policy_path))
  runs = [rollout(env, v, policy=policy, steps=EPISODE) for v in vectors]
  np.savez_compressed(out, returns=np.array([r[2].sum() for r in runs]),
                      success=np.array([r[3].max() for r in runs]))


def settle(task, out, steps):
  env = make_env(task)
  vector = draw_vectors(env, task, 1, np.random.default_rng(0))[0]
  obs = reset_to(env, vector)
  offsets = [obs[:3] - env.data.mocap_pos[0]]
  for _ in range(steps):
    obs, *_ = env.step(np.array([0.0, 0.0, 0.0, -1.0]))
    offsets.append(obs[:3] - env.data.mocap_pos[0])
  np.savez_compressed(out, offsets=np.asarray(offsets))


def speed(task, steps):
  import time  # pylint: disable=import-outside-toplevel
  env = make_env(task)
  rng = np.random.default_rng(0)
  actions = rng.uniform(-1, 1, (steps, 4)).astype(np.float32)
  env.reset()
  elapsed, t = 0.0, 0
  while t < steps:
    if env.curr_path_length >= EPISODE:
      env.reset()
    start = time.process_time()
    env.step(actions[t])
    elapsed += time.process_time() - start
    t += 1
  print(f"{steps / elapsed:.1f}")


# The reach grid (x, y, z): the mocap's range in y, its floor and the tasks'
# heights in z, both sides of the hand's start in x.
REACH_GRID = (np.linspace(-0.3, 0.3, 5), np.linspace(0.4, 1.0, 25),
              np.array([0.05, 0.075, 0.1, 0.15, 0.2, 0.25, 0.3]))


def reach(out, steps):
  env = make_env("sweep-into")  # any task: its objects do not collide here
  env.reset()
  model, data = env.model, env.data
  model.geom_contype[:] = 0
  model.geom_conaffinity[:] = 0
  start_qpos = data.qpos.copy()
  start = data.mocap_pos[0].copy()
  points = np.stack(np.meshgrid(*REACH_GRID, indexing="ij"), -1).reshape(-1, 3)
  tcps = []
  for point in points:
    data.qpos[:], data.qvel[:] = start_qpos, 0.0
    pos = start.copy()
    for _ in range(steps):
      pos = pos + np.clip(point - pos, -0.01, 0.01)
      data.mocap_pos[0] = pos
      mujoco.mj_step(model, data, nstep=env.frame_skip)
    tcps.append((data.body("rightpad").xpos + data.body("leftpad").xpos) / 2)
  np.savez(out, points=points, tcp=np.asarray(tcps))
  print(f"reach: {len(points)} points -> {out}")


def arm(task):
  model = make_env(task).model
  chain, body = [], model.body("hand").id
  while body != model.body("base").id:
    chain.append(body)
    body = model.body_parentid[body]
  chain = chain[::-1]
  rows = [b for b in range(model.nbody) if b in chain or (
      model.body_parentid[b] in chain[:-1] and model.body_mass[b] >= 1e-3)]
  fmt = lambda v: "(" + ", ".join(f"{x:.9g}" for x in v) + ")"
  for b in rows:
    row = [repr(model.body(b).name), repr(model.body(model.body_parentid[b]).name),
           fmt(model.body_pos[b]), fmt(model.body_quat[b]),
           f"{model.body_mass[b]:.9g}", fmt(model.body_ipos[b]),
           fmt(model.body_iquat[b]), fmt(model.body_inertia[b])]
    if model.body_jntnum[b]:
      j = model.body_jntadr[b]
      dof = model.jnt_dofadr[j]
      assert tuple(model.jnt_axis[j]) == (0, 0, 1) and not model.jnt_pos[j].any()
      row += [repr(model.joint(j).name), fmt(model.jnt_range[j]),
              f"{model.dof_damping[dof]:.9g}", f"{model.dof_armature[dof]:.9g}"]
    else:
      row += ["None"] * 4
    print("    (" + ", ".join(row) + "),")


FINGER_GEOMS = ("rightclaw_it", "rightpad_geom", "leftclaw_it", "leftpad_geom")


def _surface(model, g):
  return {"condim": int(model.geom_condim[g]),
          "friction": [float(x) for x in model.geom_friction[g]],
          "solref": [float(x) for x in model.geom_solref[g]],
          "solimp": [float(x) for x in model.geom_solimp[g][:3]],
          "margin": float(model.geom_margin[g])}


def _hull_in_hand_frame(model, data, g):
  """The vertices of mesh geom ``g``'s convex hull (what MuJoCo collides),
  in the ``hand`` body's frame, to 0.1 mm."""
  from scipy.spatial import ConvexHull  # pylint: disable=import-outside-toplevel
  mesh = model.geom_dataid[g]
  start = model.mesh_vertadr[mesh]
  local = model.mesh_vert[start:start + model.mesh_vertnum[mesh]]
  world = local @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
  hand = model.body("hand").id
  in_hand = (world - data.xpos[hand]) @ data.xmat[hand].reshape(3, 3)
  hull = in_hand[ConvexHull(in_hand).vertices]
  return [[round(float(x), 4) for x in v] for v in hull]


def gripper(out):
  import json  # pylint: disable=import-outside-toplevel
  record = {"fingers": {}, "tasks": {}}
  for task in sorted(EXPERTS):
    env = make_env(task)
    env.reset()
    model, data = env.model, env.data
    hand = model.body("hand").id
    rot = data.xmat[hand].reshape(3, 3)
    surfaces = {}
    for g in range(model.ngeom):
      if not (model.geom_contype[g] or model.geom_conaffinity[g]):
        continue
      name = model.geom(g).name
      body = model.body(model.geom_bodyid[g]).name
      if name in FINGER_GEOMS:
        record["fingers"][name] = {
            "size": [float(x) for x in model.geom_size[g]],
            "centre": [float(x) for x in
                       rot.T @ (data.geom_xpos[g] - data.xpos[hand])],
            **_surface(model, g)}
      elif body == "right_hand":
        surfaces["hand_base"] = _surface(model, g)
        record["hand_base_hull"] = _hull_in_hand_frame(model, data, g)
      elif body in ("tablelink", "RetainingWall", "world"):
        surfaces.setdefault("table", _surface(model, g))
      elif not body.startswith("right_"):
        surfaces.setdefault("objects", {})[body] = _surface(model, g)
    record["tasks"][task] = surfaces
  with open(out, "w", encoding="utf-8") as f:
    json.dump(record, f, indent=1, sort_keys=True)
  print(f"gripper: {len(record['fingers'])} finger geoms, "
        f"{len(record['tasks'])} tasks -> {out}")


# (task, task vector, hand start): the hand walked along +y into a flat
# face (tests/test_metaworld_part1.py's cases).
WALLS = (("window-open", (0.0, 0.8, 0.16), (0.1, 0.6, 0.16)),
         ("window-open", (0.0, 0.8, 0.16), (-0.1, 0.6, 0.16)),
         ("button-press", (0.0, 0.9, 0.115), (0.08, 0.6, 0.115)))


def walls():
  """Where the hand stops against flat faces: the mocap walked to each start,
  then 1 cm per step along +y for 300 steps (20+ cm past the face); prints
  the hand body's y + 0.053 (the front of the base's hull)."""
  import mujoco  # pylint: disable=import-outside-toplevel
  for task, vector, start in WALLS:
    env = make_env(task)
    reset_to(env, vector)
    m, d = env.model, env.data
    start = np.asarray(start)
    for _ in range(100):
      d.mocap_pos[0] += np.clip(start - d.mocap_pos[0], -0.01, 0.01)
      mujoco.mj_step(m, d, nstep=5)
    for i in range(300):
      d.mocap_pos[0] = (start[0], min(start[1] + 0.01 * i, 1.0), start[2])
      mujoco.mj_step(m, d, nstep=5)
    front = d.xpos[m.body("hand").id][1] + 0.053
    print(f"{task} {vector} from {tuple(float(x) for x in start)}: {front:.4f}")


def main(argv=None):
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  sub = parser.add_subparsers(dest="command", required=True)
  p = sub.add_parser("record")
  p.add_argument("task", choices=sorted(EXPERTS))
  p.add_argument("out")
  p.add_argument("--resets", type=int, default=10)
  p.add_argument("--steps", type=int, default=200)
  p.add_argument("--seed", type=int, default=0)
  p.add_argument("--vectors", default=None,
                 help="a .npy of task vectors to record instead of drawn ones")
  p = sub.add_parser("expert")
  p.add_argument("task", choices=sorted(EXPERTS))
  p.add_argument("out")
  p.add_argument("--vectors", required=True)
  p.add_argument("--steps", type=int, default=EPISODE)
  p.add_argument("--multiccd", action="store_true")
  p = sub.add_parser("serve")
  p.add_argument("task", choices=sorted(EXPERTS))
  p = sub.add_parser("speed")
  p.add_argument("task", choices=sorted(EXPERTS))
  p.add_argument("--steps", type=int, default=5000)
  p = sub.add_parser("settle")
  p.add_argument("task", choices=sorted(EXPERTS))
  p.add_argument("out")
  p.add_argument("--steps", type=int, default=60)
  p = sub.add_parser("reach")
  p.add_argument("out")
  p.add_argument("--steps", type=int, required=True)
  p = sub.add_parser("arm")
  p.add_argument("task", nargs="?", default="button-press",
                 choices=sorted(EXPERTS))
  sub.add_parser("walls")
  p = sub.add_parser("gripper")
  p.add_argument("out")
  p = sub.add_parser("transfer")
  p.add_argument("task", choices=sorted(EXPERTS))
  p.add_argument("policy")
  p.add_argument("out")
  p.add_argument("--vectors", required=True)
  p.add_argument("--reset_steps", type=int, default=None)
  p.add_argument("--weld_timeconst", type=float, default=None)
  args = parser.parse_args(argv)
  if args.command == "record":
    record(args.task, args.out, args.resets, args.steps, args.seed,
           None if args.vectors is None else np.load(args.vectors))
  elif args.command == "expert":
    expert(args.task, args.out, np.load(args.vectors), args.steps,
           args.multiccd)
  elif args.command == "serve":
    serve(args.task)
  elif args.command == "speed":
    speed(args.task, args.steps)
  elif args.command == "settle":
    settle(args.task, args.out, args.steps)
  elif args.command == "reach":
    reach(args.out, args.steps)
  elif args.command == "arm":
    arm(args.task)
  elif args.command == "walls":
    walls()
  elif args.command == "gripper":
    gripper(args.out)
  else:
    transfer(args.task, args.policy, args.out, np.load(args.vectors),
             args.reset_steps, args.weld_timeconst)


if __name__ == "__main__":
  main()

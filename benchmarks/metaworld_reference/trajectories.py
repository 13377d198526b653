"""Per-step trajectories of one SAC policy on ours and on native, matched resets.

Where ``compare.py transfer`` reports success on each side, this records
why they differ: for every matched reset and step, on both sides, the
observation (hand xyz, gripper opening, object block), the action, reward,
success, the tcp (mean of the finger-tip sites), the mocap position, the
object joints' qpos and the hand's contacts (native: MuJoCo's contact list;
ours: the same collision pass run by native MuJoCo on our model at our
state, since collision depends only on positions).

  python benchmarks/metaworld_reference/trajectories.py record \\
      --task button-press --workdir runs/transfer_sac_button-press-v2 \\
      --seed_index 0 --out traj/bp_s3
      writes traj/bp_s3/{ours,native}.npz (+ policy.npz, vectors.npy)
  python benchmarks/metaworld_reference/trajectories.py analyze \\
      --task button-press --out traj/bp_s3
      the divergence report (episodes that succeed on ours and fail on
      native: where the hand stops, the button's travel, the contacts,
      the observation at steps 0 and 1)
  python benchmarks/metaworld_reference/trajectories.py ours \\
      --task button-press --out traj/bp_s3 [--set k=v]
      replays the same policy on ours with env config overrides (a
      candidate change of the model's parameters) and prints
      its success and per-episode agreement with the recorded native side
  (native side, run by ``record`` in the reference venv:
   trajectories.py native TASK POLICY.npz OUT.npz --vectors V.npy)
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
EPISODE = 500
# Hand colliders on each side, for the contact summary. The original's
# gripper base (its mesh eGripperBase) is a geom of the arm's last link,
# right_hand, not of the hand body.
NATIVE_HAND_BODIES = ("hand", "right_hand", "rightclaw", "rightpad",
                      "leftclaw", "leftpad", "right_l6", "right_l5", "right_l4")
OUR_HAND_GEOMS = ("hand_base_col", "rightpad_geom", "leftpad_geom",
                  "rightclaw_it", "leftclaw_it")


# ----- native side (reference venv) -----------------------------------------
def _native_contacts(env):
  m, d = env.model, env.data
  hand = {m.body(b).id for b in NATIVE_HAND_BODIES if _has_body(m, b)}
  out = set()
  for c in d.contact[:d.ncon]:
    b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
    if (b1 in hand) == (b2 in hand):
      continue
    h, o = (c.geom1, c.geom2) if b1 in hand else (c.geom2, c.geom1)
    hn = m.geom(h).name or f"{m.body(m.geom_bodyid[h]).name}#{h}"
    on = m.geom(o).name or f"{m.body(m.geom_bodyid[o]).name}#{o}"
    out.add(f"{hn}>{on}")
  return ";".join(sorted(out))


def _has_body(m, name):
  try:
    m.body(name)
    return True
  except KeyError:
    return False


def native(task, policy_path, out, vectors):
  import native as nat  # pylint: disable=import-outside-toplevel
  import policy_export  # pylint: disable=import-outside-toplevel
  env = nat.make_env(task, goal_observable=False)
  act = policy_export.numpy_policy(policy_path)
  rec = {k: [] for k in ("obs", "action", "reward", "success", "tcp", "mocap",
                         "qpos", "contacts")}
  for v in vectors:
    obs = nat.reset_to(env, v)
    ep = {k: [] for k in rec}

    def log(obs, a, r, s):
      ep["obs"].append(obs.copy())
      ep["action"].append(a)
      ep["reward"].append(r)
      ep["success"].append(s)
      ep["tcp"].append(env.tcp_center.copy())
      ep["mocap"].append(env.data.mocap_pos[0].copy())
      ep["qpos"].append(env.data.qpos[9:].copy())
      ep["contacts"].append(_native_contacts(env))

    log(obs, np.zeros(4, np.float32), 0.0, 0.0)
    for _ in range(EPISODE):
      a = np.clip(act(obs), -1, 1).astype(np.float32)
      obs, r, _, _, info = env.step(a)
      log(obs, a, float(r), float(info["success"]))
    for k in rec:
      rec[k].append(ep[k])
  arrays = {k: np.asarray(v) for k, v in rec.items() if k != "contacts"}
  arrays["contacts"] = np.asarray(rec["contacts"], dtype=str)
  np.savez_compressed(out, **arrays)


# ----- our side ---------------------------------------------------------------
def _our_rollout(task, vectors, act, overrides=None):
  import jax  # pylint: disable=import-outside-toplevel
  import jax.numpy as jnp  # pylint: disable=import-outside-toplevel
  from mrn_jax.envs.metaworld import TASKS as ENVS, base  # pylint: disable=import-outside-toplevel
  config = base.default_config()
  config.goal_observable = False
  for k, v in (overrides or {}).items():
    setattr(config, k, v)
  env = ENVS[task](config)
  reset = jax.jit(jax.vmap(env.reset_to_task))
  n_hand = env.num_hand_qpos

  @jax.jit
  def step(state, action):
    state = jax.vmap(env.step)(state, action)
    return state, extract(state)

  def extract(state):
    d = state.data
    return (state.obs, state.reward, state.metrics["success"],
            jax.vmap(env.tcp_center)(d), d.mocap_pos[:, 0], d.qpos[:, n_hand:],
            d.qpos[:, :n_hand])

  state = reset(jax.random.split(jax.random.PRNGKey(0), len(vectors)),
                jnp.asarray(vectors, jnp.float32))
  logs = [jax.tree.map(np.asarray, extract(state))]
  actions = [np.zeros((len(vectors), 4), np.float32)]
  for _ in range(EPISODE):
    a = np.asarray(act(np.asarray(state.obs)), np.float32)
    state, x = step(state, jnp.asarray(a))
    logs.append(jax.tree.map(np.asarray, x))
    actions.append(a)
  names = ("obs", "reward", "success", "tcp", "mocap", "qpos", "hand_qpos")
  rec = {n: np.swapaxes(np.stack([l[i] for l in logs]), 0, 1)
         for i, n in enumerate(names)}
  rec["reward"] = rec["reward"].copy()
  rec["reward"][:, 0] = 0.0
  rec["success"] = rec["success"].copy()
  rec["success"][:, 0] = 0.0
  rec["action"] = np.swapaxes(np.stack(actions), 0, 1)
  return env, rec


def _our_contacts(env, rec, vectors, steps):
  """Hand contacts of our model at recorded states (native MuJoCo collision)."""
  import mujoco  # pylint: disable=import-outside-toplevel
  m = env.mj_model
  d = mujoco.MjData(m)
  hand = {m.geom(g).id for g in OUR_HAND_GEOMS}
  movable = env._movable_body  # pylint: disable=protected-access
  out = np.empty((len(vectors), len(steps)), dtype=object)
  body_pos0 = m.body_pos.copy()
  for i, v in enumerate(vectors):
    if movable is not None:
      m.body_pos[movable] = env._movable_body_pos(np.asarray(v))  # pylint: disable=protected-access
    for j, t in enumerate(steps):
      d.qpos[:env.num_hand_qpos] = rec["hand_qpos"][i, t]
      d.qpos[env.num_hand_qpos:] = rec["qpos"][i, t]
      mujoco.mj_forward(m, d)
      names = set()
      for c in d.contact[:d.ncon]:
        g1, g2 = int(c.geom1), int(c.geom2)
        if (g1 in hand) == (g2 in hand) or c.dist > 0:
          continue
        h, o = (g1, g2) if g1 in hand else (g2, g1)
        names.add(f"{m.geom(h).name}>{m.geom(o).name}")
      out[i, j] = ";".join(sorted(names))
  m.body_pos[:] = body_pos0
  return out


def record(args):
  import compare  # pylint: disable=import-outside-toplevel
  import policy_export  # pylint: disable=import-outside-toplevel
  os.makedirs(args.out, exist_ok=True)
  weights = os.path.join(args.out, "policy.npz")
  if args.weights:  # an exported actor (policy_export.py)
    shutil.copyfile(args.weights, weights)
    step = "exported"
  else:
    step = policy_export.save_actor(args.workdir, weights, args.seed_index,
                                    args.step)
  vectors = compare.matched_vectors(args.task, args.resets, args.seed)
  np.save(os.path.join(args.out, "vectors.npy"), vectors)
  print(f"{args.workdir}[{args.seed_index}] step {step}: native ...", flush=True)
  subprocess.run([compare.native_python(args.venv), os.path.abspath(__file__),
                  "native", args.task, weights,
                  os.path.join(args.out, "native.npz"), "--vectors",
                  os.path.join(args.out, "vectors.npy")], check=True)
  print("ours ...", flush=True)
  act = policy_export.numpy_policy(weights)
  _, rec = _our_rollout(args.task, vectors, act)
  np.savez_compressed(os.path.join(args.out, "ours.npz"), **rec)
  analyze(args)


# ----- analysis -------------------------------------------------------------------
def _load(out):
  n = dict(np.load(os.path.join(out, "native.npz")))
  o = dict(np.load(os.path.join(out, "ours.npz")))
  return o, n


def _first(success):
  """Index of the first successful step per episode (-1: never)."""
  s = success > 0
  return np.where(s.any(1), s.argmax(1), -1)


def analyze(args):
  o, n = _load(args.out)
  so, sn = o["success"].max(1), n["success"].max(1)
  print(f"success ours {so.mean():.2f}, native {sn.mean():.2f}; "
        f"ours-only {int(((so > 0) & (sn == 0)).sum())}, native-only "
        f"{int(((so == 0) & (sn > 0)).sum())}, both {int(((so > 0) & (sn > 0)).sum())}, "
        f"neither {int(((so == 0) & (sn == 0)).sum())}")
  # Observation at reset and after one step.
  for t in (0, 1):
    d = np.abs(o["obs"][:, t] - n["obs"][:, t])
    worst = np.argsort(-d.max(0))[:5]
    print(f"obs step {t}: max |ours - native| {d.max():.2e}; largest slots " +
          ", ".join(f"[{k}] {d[:, k].max():.2e}" for k in worst))
  a = np.abs(o["action"][:, 1] - n["action"][:, 1])
  print(f"first action: max |ours - native| {a.max():.2e}")
  # Where the sides part: first step the hand differs by > 1 cm / 5 mm.
  hand_gap = np.linalg.norm(o["obs"][:, :, :3] - n["obs"][:, :, :3], axis=-1)
  print("hand |ours - native| (mm), median [max] over episodes, at steps " +
        ", ".join(f"{t}: {1000 * np.median(hand_gap[:, t]):.1f} "
                  f"[{1000 * hand_gap[:, t].max():.1f}]"
                  for t in (0, 1, 10, 20, 30) if t < hand_gap.shape[1]))
  if args.task == "button-press":
    contacts = None
    if not args.no_contacts:
      from mrn_jax.envs.metaworld import TASKS as ENVS, base  # pylint: disable=import-outside-toplevel
      env = ENVS[args.task](base.default_config())
      vectors = np.load(os.path.join(args.out, "vectors.npy"))
      travel = o["obs"][:, :, 5] - o["obs"][:, :1, 5]
      t = np.maximum((travel > 0.002).argmax(1), 0)
      contacts = [_our_contacts(
          env, {k: o[k][i:i + 1] for k in ("hand_qpos", "qpos")},
          vectors[i:i + 1], [t[i]])[0, 0] for i in range(len(vectors))]
    _button_report(o, n, so, sn, contacts)
  else:
    _object_report(args, o, n, so, sn)
  _returns_report(o, n)
  return o, n


def _returns_report(o, n):
  """Where the returns part: each side's return before and after its own
  first success, the reward rate, gripper opening (obs[3]) and tcp-object
  distance after it, over the episodes that succeed on both sides."""
  ro, rn = o["reward"].sum(1), n["reward"].sum(1)
  print(f"\nreturns: ours {ro.mean():.0f}, native {rn.mean():.0f}; native - "
        f"ours per episode, median {np.median(rn - ro):.0f} [quartiles "
        f"{np.percentile(rn - ro, 25):.0f}, {np.percentile(rn - ro, 75):.0f}]")
  both = np.where((o["success"].max(1) > 0) & (n["success"].max(1) > 0))[0]
  if not len(both):
    return
  rows = {}
  for side, x in (("ours", o), ("native", n)):
    first = _first(x["success"])[both]
    steps = np.arange(x["reward"].shape[1])[None]
    after = steps >= first[:, None]
    reward = x["reward"][both]
    gap = np.linalg.norm(x["tcp"][both] - x["obs"][both, :, 4:7], axis=-1)
    rows[side] = [np.mean(np.sum(reward * ~after, 1)),
                  np.mean(np.sum(reward * after, 1)), np.mean(first),
                  np.sum(reward * after) / after.sum(),
                  np.sum(x["obs"][both, :, 3] * after) / after.sum(),
                  1000 * np.sum(gap * after) / after.sum()]
  print(f"the {len(both)} episodes that succeed on both sides (means):")
  print("| side | return before success | return from success | first "
        "success step | reward per step after | gripper obs[3] after | "
        "tcp - object after (mm) |")
  print("|---|---|---|---|---|---|---|")
  for side, v in rows.items():
    print(f"| {side} | {v[0]:.0f} | {v[1]:.0f} | {v[2]:.0f} | {v[3]:.2f} | "
          f"{v[4]:.3f} | {v[5]:.1f} |")
  hand = np.linalg.norm(o["obs"][both, :, :3] - n["obs"][both, :, :3], axis=-1)
  part = np.where((hand > 0.01).any(1), (hand > 0.01).argmax(1), -1)
  print(f"hands more than 1 cm apart: in {int((part >= 0).sum())} of "
        f"{len(both)}, first at step {np.median(part[part >= 0]) if (part >= 0).any() else '-'} (median)")


def _object_report(args, o, n, so, sn):
  """Any task: where ours first moves the object (obs[4:7] by > 2 mm), the
  hand/tcp offset from it on each side then, and the contacts there."""
  from mrn_jax.envs.metaworld import TASKS as ENVS, base  # pylint: disable=import-outside-toplevel
  env = ENVS[args.task](base.default_config())
  vectors = np.load(os.path.join(args.out, "vectors.npy"))
  moved = {k: np.linalg.norm(x["obs"][:, :, 4:7] - x["obs"][:, :1, 4:7], axis=-1)
           for k, x in (("ours", o), ("native", n))}
  first = np.where((moved["ours"] > 0.002).any(1),
                   (moved["ours"] > 0.002).argmax(1), -1)
  for name, mask in (("ours only", (so > 0) & (sn == 0)),
                     ("both", (so > 0) & (sn > 0)),
                     ("native only", (so == 0) & (sn > 0))):
    idx = np.where(mask)[0]
    print(f"\n{name}: {len(idx)} episodes")
    if not len(idx):
      continue
    print("| ep | t (ours moves it) | tcp - obj ours | tcp - obj native | "
          "max move ours / native | first success ours / native | our contacts"
          " at t | native contacts at t |")
    print("|---|---|---|---|---|---|---|---|")
    fo, fn = _first(o["success"]), _first(n["success"])
    for i in idx:
      t = max(first[i], 0)
      c = _our_contacts(env, {k: o[k][i:i + 1] for k in ("hand_qpos", "qpos")},
                        vectors[i:i + 1], [t])[0, 0]
      print(f"| {i} | {t} | {_v(o['tcp'][i, t] - o['obs'][i, t, 4:7])} | "
            f"{_v(n['tcp'][i, t] - n['obs'][i, t, 4:7])} | "
            f"{moved['ours'][i].max():.3f} / {moved['native'][i].max():.3f} | "
            f"{fo[i]} / {fn[i]} | {c} | {n['contacts'][i, t]} |")


DISC_RADIUS = 0.043  # the native disc (cylinder r 0.043, buttonbox.xml)
PAD_HALF_WIDTH = 0.015  # a finger's half-width along world x


def _disc_top(dx):
  """Height of the round disc's rim above its centre under a finger at x
  offset ``dx`` (the finger's closest point to the axis; nan: none under)."""
  xmin = np.maximum(np.abs(dx) - PAD_HALF_WIDTH, 0.0)
  h2 = DISC_RADIUS ** 2 - xmin ** 2
  return np.where(h2 > 0, np.sqrt(np.maximum(h2, 0.0)), np.nan)


def _button_report(o, n, so, sn, contacts=None):
  """Where ours first pushes the button (travel > 2 mm) and whether the
  finger tips are then above the round native disc."""
  travel = {k: x["obs"][:, :, 5] - x["obs"][:, :1, 5] for k, x in
            (("ours", o), ("native", n))}
  push = travel["ours"] > 0.002
  first_push = np.where(push.any(1), push.argmax(1), -1)
  disc = o["obs"][:, 0, 4:7]
  groups = {"ours only": (so > 0) & (sn == 0), "both": (so > 0) & (sn > 0),
            "native only": (so == 0) & (sn > 0)}
  print("\nbutton: success needs 0.0735 m of travel (obs y within 0.02 of the "
        "hole, 0.0935 m in front of it), past the joint's 0.06 range")
  print("| episodes | n | first push on ours (step, median) | tip height over "
        "disc centre then, ours: median [min, max] | tips above the round disc"
        " | native tip height, same step | max travel ours / native (median) |")
  print("|---|---|---|---|---|---|---|")
  for name, mask in groups.items():
    idx = np.where(mask & (first_push >= 0))[0]
    if not len(idx):
      continue
    t = first_push[idx]
    z = o["tcp"][idx, t, 2] - disc[idx, 2]
    zn = n["tcp"][idx, t, 2] - disc[idx, 2]
    above = z > np.nan_to_num(_disc_top(o["tcp"][idx, t, 0] - disc[idx, 0]),
                              nan=-1.0)
    print(f"| {name} | {len(idx)} | {np.median(t):.0f} | {np.median(z):.4f} "
          f"[{z.min():.4f}, {z.max():.4f}] | {int(above.sum())} of {len(idx)} | "
          f"{np.median(zn):.4f} | {np.median(travel['ours'][idx].max(1)):.3f} / "
          f"{np.median(travel['native'][idx].max(1)):.3f} |")
  idx = np.where(groups["ours only"])[0]
  held = (travel["native"][idx].max(1) >= 0.066) & (
      travel["native"][idx].max(1) < 0.0735)
  print(f"\nours-only episodes whose native button stops at the collar "
        f"(0.066-0.0735 m): {int(held.sum())} of {len(idx)}; below 0.06 m "
        f"(the finger missed or slid off): "
        f"{int((travel['native'][idx].max(1) < 0.06).sum())}")
  print("\nours-only episodes: at ours' first push t: tip (tcp) offset from "
        "the disc centre on each side, contacts there")
  print("| ep | t | tip - disc, ours | tip - disc, native | native max travel |"
        " our contacts at t | native contacts at t |")
  print("|---|---|---|---|---|---|---|")
  for j, i in enumerate(idx):
    t = first_push[i]
    ours_c = contacts[i] if contacts is not None else ""
    print(f"| {i} | {t} | {_v(o['tcp'][i, t] - disc[i])} | "
          f"{_v(n['tcp'][i, t] - disc[i])} | {travel['native'][i].max():.3f} | "
          f"{ours_c} | {n['contacts'][i, t]} |")
  return first_push


def _v(x):
  return "(" + ", ".join(f"{c:.3f}" for c in x) + ")"


def ours(args):
  import policy_export  # pylint: disable=import-outside-toplevel
  overrides = {}
  for kv in args.set or ():
    k, v = kv.split("=", 1)
    overrides[k] = eval(v)  # pylint: disable=eval-used
  vectors = np.load(os.path.join(args.out, "vectors.npy"))
  act = policy_export.numpy_policy(os.path.join(args.out, "policy.npz"))
  _, rec = _our_rollout(args.task, vectors, act, overrides)
  o, n = _load(args.out)
  s = rec["success"].max(1)
  print(f"{overrides}: success ours {s.mean():.2f} (recorded ours "
        f"{o['success'].max(1).mean():.2f}, native {n['success'].max(1).mean():.2f});"
        f" agreement with native {(s == n['success'].max(1)).mean():.2f}")
  return rec


def main(argv=None):
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  sub = parser.add_subparsers(dest="command", required=True)
  p = sub.add_parser("native")
  p.add_argument("task")
  p.add_argument("policy")
  p.add_argument("out")
  p.add_argument("--vectors", required=True)
  for name in ("record", "analyze", "ours"):
    p = sub.add_parser(name)
    p.add_argument("--task", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--workdir")
    p.add_argument("--weights", help="record: an actor exported by "
                   "policy_export.py, instead of --workdir")
    p.add_argument("--seed_index", type=int, default=0)
    p.add_argument("--step", type=int, default=None)
    p.add_argument("--resets", type=int, default=50)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--venv", default=os.path.join(os.path.dirname(
        os.path.dirname(HERE)), ".venv-metaworld"))
    p.add_argument("--no_contacts", action="store_true",
                   help="analyze: skip our contact pass")
    p.add_argument("--set", nargs="*", help="ours: config overrides k=v")
  args = parser.parse_args(argv)
  if args.command == "native":
    native(args.task, args.policy, args.out, np.load(args.vectors))
  elif args.command == "record":
    record(args)
  elif args.command == "analyze":
    analyze(args)
  else:
    ours(args)


if __name__ == "__main__":
  main()

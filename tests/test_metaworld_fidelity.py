"""Our MJX Meta-world tasks against recorded native Meta-world trajectories.

``tests/data/metaworld_native/<task>.npz`` were made by
``benchmarks/metaworld_reference/native.py record <task> OUT --resets 6
--steps 60 --seed 1`` with Farama ``metaworld`` 3.1.1 (the reference venv):
6 matched resets, Meta-world's v3 expert's actions (closed-loop on the
native env) and smooth random actions, with the native hand, gripper,
object positions and rewards. Here the same actions are replayed open-loop
from the same resets on our tasks, so fidelity is checked without the
second venv. One compile per task: each replays in the rollout program the
other Meta-world test files share (``tests/metaworld_rollouts.py``).

Targets: hand within 1 cm of the native one after 10 and 50 steps, objects
within 2 cm after 50 expert steps, the return of the 60 steps within 10%
(medians over the resets). ``KNOWN_GAPS`` holds the measured bound of each
place our model still misses a target, with its cause; a change that makes
one of them worse fails too.
"""

import os

import numpy as np
import pytest

from mrn_jax.envs.metaworld import TASKS, fidelity

import metaworld_rollouts

# Each task replays in the shared rollout program (tests/metaworld_rollouts.py),
# compiled once in this group's process.
pytestmark = pytest.mark.xdist_group(metaworld_rollouts.XDIST_GROUP)

DATA = os.path.join(os.path.dirname(__file__), "data", "metaworld_native")
HAND_TARGET = 0.01  # m, after 10 and 50 steps
OBJECT_TARGET = 0.02  # m, after 50 expert steps
RETURN_TARGET = 0.10  # relative error of the 60-step return

# (task, actions, what) -> bound, where the target is not met yet.
KNOWN_GAPS = {
    # The expert pushes the button in from step ~45: our button gives way
    # faster than the native one (2 cm ahead at step 50); the box and disc are
    # primitive envelopes of the original's meshes.
    ("button-press", "expert", "hand@50"): 0.025,
    ("button-press", "expert", "object@50"): 0.025,
    # The native door's handle meets the hand a few mm earlier (our capsule
    # grip stands for two cylinders).
    ("door-open", "expert", "hand@50"): 0.015,
    # The native fingers land on the puck, press it 1.6 cm into the table
    # and carry it between the claws; our pads (one box per finger where the
    # original has a claw and a pad) close beside it, so the grasp differs.
    ("sweep-into", "expert", "hand@50"): 0.08,
    ("sweep-into", "expert", "object@50"): 0.08,
    ("sweep-into", "expert", "return"): 0.25,
    # Positions agree (< 1 cm); the gripper opening on the handle differs by
    # 0.13, which the grasp term of the reward reads.
    ("hammer", "expert", "return"): 0.45,
}


@pytest.fixture(scope="module", params=sorted(TASKS))
def replayed(request):
  task = request.param
  recording = dict(np.load(os.path.join(DATA, f"{task}.npz")))
  replay = metaworld_rollouts.shared(task).replay
  ours = {kind: replay(recording["task_vectors"],
                       recording[f"{kind}_actions"])
          for kind in fidelity.ACTION_KINDS}
  return task, recording, ours


def _bound(task, kind, what, target):
  return KNOWN_GAPS.get((task, kind, what), target)


@pytest.mark.parametrize("kind", fidelity.ACTION_KINDS)
def test_open_loop_hand_and_objects_follow_native(replayed, kind):
  task, recording, ours = replayed
  errors = fidelity.errors(task, recording[f"{kind}_frames"],
                           ours[kind]["frames"], steps=(10, 50))
  for step in (10, 50):
    hand = float(np.median(errors[step]["hand"]))
    bound = _bound(task, kind, f"hand@{step}", HAND_TARGET)
    assert hand <= bound, (task, kind, step, hand, bound)
  if kind == "expert":
    obj = float(np.median(errors[50]["object"]))
    bound = _bound(task, kind, "object@50", OBJECT_TARGET)
    assert obj <= bound, (task, obj, bound)


@pytest.mark.parametrize("kind", fidelity.ACTION_KINDS)
def test_return_along_the_replay_matches_native(replayed, kind):
  task, recording, ours = replayed
  native = np.median(recording[f"{kind}_reward"].sum(axis=1))
  mine = np.median(ours[kind]["reward"].sum(axis=1))
  bound = _bound(task, kind, "return", RETURN_TARGET)
  assert abs(mine - native) <= bound * native, (task, kind, mine, native)


def test_known_gaps_are_still_gaps(replayed):
  """A bound that the model now meets is stale: tighten it or drop it."""
  task, recording, ours = replayed
  for (gap_task, kind, what), bound in KNOWN_GAPS.items():
    if gap_task != task:
      continue
    if what == "return":
      native = np.median(recording[f"{kind}_reward"].sum(axis=1))
      value = abs(np.median(ours[kind]["reward"].sum(axis=1)) - native) / native
      target = RETURN_TARGET
    else:
      name, step = what.split("@")
      value = float(np.median(fidelity.errors(
          task, recording[f"{kind}_frames"], ours[kind]["frames"],
          steps=(int(step),))[int(step)][name]))
      target = HAND_TARGET if name == "hand" else OBJECT_TARGET
    assert value > target, f"{task} {kind} {what}: {value:.4f} meets the target now"

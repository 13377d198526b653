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
within 2 cm after 50 expert steps, the gripper's opening (obs[3]) within
0.05 after 50 steps, the return of the 60 steps within 10% (medians over
the resets). ``KNOWN_GAPS`` holds the measured bound of each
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
GRIPPER_TARGET = 0.05  # |obs[3] difference| after 50 steps
RETURN_TARGET = 0.10  # relative error of the 60-step return

# (task, actions, what) -> bound, where the target is not met yet.
KNOWN_GAPS = {
    # The expert pushes the button in from step ~45: our button gives way
    # faster than the native one (2 cm ahead at step 50); the box and disc are
    # primitive envelopes of the original's meshes.
    ("button-press", "expert", "hand@50"): 0.025,
    ("button-press", "expert", "object@50"): 0.025,
    # Our hand reaches the door's handle about 2 cm further along y by step
    # 25 (our capsule grip stands for two cylinders); in two of the six
    # resets our closing fingers then land on top of the handle and stay
    # there, where the native ones come down beside it.
    ("door-open", "expert", "hand@50"): 0.035,
    # The native fingers press the puck 1.6 cm into the table and carry it
    # between the claws; ours (one box per finger where the original has a
    # claw and a pad) carry it 1.3 cm off the native path by step 50, a
    # little wider open.
    ("sweep-into", "expert", "hand@50"): 0.017,
    ("sweep-into", "expert", "gripper@50"): 0.10,
    # Positions agree (< 1 cm) and the grip on the handle within 0.03; the
    # return's grasp and placing terms still read the hammer 15% higher.
    ("hammer", "expert", "return"): 0.20,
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
def test_open_loop_gripper_opening_follows_native(replayed, kind):
  """The fingers' opening where they hold an object (the hammer's handle,
  the puck) shows how hard the contact pushes back: with pyramidal contacts
  not softened as elliptic ones (``scene.soften_as_elliptic``) the pads sank
  into the handle, 0.13 narrower than native, and around the puck 0.29."""
  task, recording, ours = replayed
  errors = fidelity.errors(task, recording[f"{kind}_frames"],
                           ours[kind]["frames"], steps=(50,))
  gripper = float(np.median(errors[50]["gripper"]))
  bound = _bound(task, kind, "gripper@50", GRIPPER_TARGET)
  assert gripper <= bound, (task, kind, gripper, bound)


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
      target = {"hand": HAND_TARGET, "object": OBJECT_TARGET,
                "gripper": GRIPPER_TARGET}[name]
    assert value > target, f"{task} {kind} {what}: {value:.4f} meets the target now"

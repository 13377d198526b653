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
the resets). ``KNOWN_GAPS`` would hold the measured bound of a place where
our model still misses a target, with its cause.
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
FREE_HAND_BOUND = 0.001  # m, the hand under the random actions (no contact)
LIFT_TARGET = 0.01  # m, the hammer's height 45 steps into the lift

# (task, actions, what) -> bound, where the target is not met yet: none with
# the arm (hand = "arm"). With the free hand on slides the expert's hand was
# 2.0 cm off after 50 steps on button-press and 1.7 cm on sweep-into.
KNOWN_GAPS: dict = {}


@pytest.fixture(scope="module", params=sorted(TASKS))
def replayed(request):
  task = request.param
  recording = dict(np.load(os.path.join(DATA, f"{task}.npz")))
  runs = metaworld_rollouts.shared(task).replay_all(
      [(recording["task_vectors"], recording[f"{kind}_actions"])
       for kind in fidelity.ACTION_KINDS])
  ours = dict(zip(fidelity.ACTION_KINDS, runs))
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


def test_the_hand_in_free_motion_follows_the_native_arm_within_1mm(replayed):
  """Under the smooth random actions the hand meets nothing, so only the
  arm, the weld and the step's bookkeeping move it. An observation read
  before the step's last substep (mjx.step's positions without the
  kinematics of the state reached) was 1.0-1.4 mm off here on five tasks."""
  task, recording, ours = replayed
  errors = fidelity.errors(task, recording["random_frames"],
                           ours["random"]["frames"], steps=(10, 50))
  for step in (10, 50):
    hand = float(np.median(errors[step]["hand"]))
    assert hand <= FREE_HAND_BOUND, (task, step, hand)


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


def test_hammer_lifts_as_natively_where_few_iterations_drop_it():
  """``hammer_far_grasp.npz``: ``native.py record hammer OUT --steps 60
  --seed 1 --vectors V`` on two resets where, at 4 solver iterations (the
  other tasks' count), the handle slipped out of the pads as the lift
  began and the expert never lifted the hammer. At the hammer's 8 the
  hammer rises with the hand, as natively: within 1 cm of the native
  height on each reset, 45 steps in (the lift starts near step 25)."""
  recording = dict(np.load(os.path.join(DATA, "hammer_far_grasp.npz")))
  ours = metaworld_rollouts.shared("hammer").replay(
      recording["task_vectors"], recording["expert_actions"])
  native_z = recording["expert_frames"][:, 45, 6]
  error = np.abs(ours["frames"][:, 45, 6] - native_z)
  assert native_z.min() > 0.1, native_z  # natively lifted off the table
  assert error.max() <= LIFT_TARGET, (error, native_z)

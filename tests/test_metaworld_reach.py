"""The free hand (``hand = "free"``) stops where the original's arm runs out
of reach.

The free hand has no arm: without a limit it follows its mocap anywhere inside
the mocap box, where the original's 7-joint arm cannot take it (over the
sweep-into hole the native tcp stays 2 cm higher). Native MuJoCo on the
composed scene, contacts off; no compile.
"""

import numpy as np
import pytest

from mrn_jax.envs.metaworld import TASKS, base, fidelity, scene

# Native tcp (metaworld 3.1.1, every contact off; `native.py reach`) after its
# mocap walks from the hand's start to the point at 1 cm per env step and
# holds there, 200 env steps in all: mocap point -> tcp, and how near ours
# must come (m; the sphere fits the arm least well high up, where the tasks
# seldom go).
NATIVE_REACH = (
    ((0.0, 0.7, 0.1), (0.0, 0.7008, 0.0958), 0.006),  # inside the reach
    ((0.0, 0.9, 0.05), (0.0, 0.8616, 0.0680), 0.006),
    ((0.0, 1.0, 0.05), (0.0, 0.9038, 0.0923), 0.006),
    ((0.15, 0.95, 0.1), (0.1403, 0.8885, 0.1221), 0.006),
    ((-0.3, 0.9, 0.2), (-0.2886, 0.8660, 0.2067), 0.006),
    ((0.0, 1.0, 0.3), (-0.0002, 0.9650, 0.2958), 0.02),
)


@pytest.mark.parametrize("point,native,tolerance", NATIVE_REACH)
def test_the_hand_stops_where_the_native_arm_does(point, native, tolerance):
  tcp = fidelity.tcp_after_mocap_walk(fidelity.reach_scene(), point)
  assert np.linalg.norm(tcp - np.asarray(native)) < tolerance, (tcp, native)


def test_without_the_reach_the_hand_goes_past_the_native_arm():
  """The check above can fail: a hand with no reach misses by centimetres."""
  model = fidelity.reach_scene(None)
  misses = [np.linalg.norm(fidelity.tcp_after_mocap_walk(model, p) - n)
            for p, n, _ in NATIVE_REACH[1:]]
  assert min(misses) > 0.02, misses


@pytest.mark.parametrize("task", sorted(TASKS))
def test_every_task_has_the_reach_and_can_leave_it_out(task):
  """On the free hand; the arm has its own reach (no tendon)."""
  config = base.default_config()
  assert TASKS[task](config).mj_model.ntendon == 0  # the arm
  config.hand = "free"
  model = TASKS[task](config).mj_model
  assert model.ntendon == 1
  assert model.tendon_range[0, 1] == pytest.approx(scene.ARM_REACH_RADIUS)
  config.arm_reach = False
  assert TASKS[task](config).mj_model.ntendon == 0

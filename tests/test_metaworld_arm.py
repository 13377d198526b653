"""The original's 7-joint arm carries the hand (``hand = "arm"``).

After the reset the native arm still swings: Meta-world drags it from its
zero joint angles to the hand's start in 250 steps, and at the first env step
the hand is 4-5 mm off the mocap, settling to 3.7 mm of sag under the arm's
weight. A free hand (``hand = "free"``) sits at its sag at once. Native MuJoCo
on the composed scene from our settled reset; no compile.
"""

import os

import mujoco
import numpy as np
import pytest

from mrn_jax.envs.metaworld import TASKS, arm, base

# The native hand's offset from the mocap (mm; obs[:3]) under zero hand actions with the
# gripper open, env steps after the reset (metaworld 3.1.1;
# `compare.py settle`). The two scenes differ in the objects' mass the arm
# meets: none here, but the reset's random draws differ per task.
NATIVE_SETTLE_MM = {
    "button-press": {0: (4.5, 0.3, -4.3), 10: (-0.5, 0.7, -4.4),
                     40: (0.2, 0.1, -3.7)},
    "door-open": {0: (4.6, 1.4, -4.9), 10: (1.0, 0.4, -5.6),
                  40: (0.3, 0.4, -3.7)},
}
TOLERANCE_MM = 1.0
# nq, nv of the compiled native scenes (metaworld 3.1.1).
NATIVE_SIZES = {"button-press": (10, 10), "sweep-into": (16, 15),
                "hammer": (17, 16)}


def _arm_env(task):
  config = base.default_config()
  config.hand = "arm"
  return TASKS[task](config)


def _settle_offsets_mm(task, steps):
  env = _arm_env(task)
  model = env.mj_model
  data = mujoco.MjData(model)
  qpos, qvel = (np.asarray(x) for x in env.settled_hand)
  data.qpos[:len(qpos)] = qpos
  data.qvel[:len(qvel)] = qvel
  data.mocap_pos[0] = env.HAND_INIT_POS
  data.mocap_quat[0] = model.body_quat[model.body("mocap").id]
  data.ctrl[:] = (-1.0, 1.0)
  hand = model.body("hand").id
  offsets = {}
  for t in range(max(steps) + 1):
    if t:
      mujoco.mj_step(model, data, nstep=env.n_substeps)
    else:
      mujoco.mj_forward(model, data)
    if t in steps:
      offsets[t] = (data.xpos[hand] - data.mocap_pos[0]) * 1000.0
  return offsets


@pytest.mark.parametrize("task", sorted(NATIVE_SETTLE_MM))
def test_the_arm_swings_and_sags_as_the_native_one(task):
  native = NATIVE_SETTLE_MM[task]
  ours = _settle_offsets_mm(task, tuple(native))
  for t, offset in native.items():
    assert np.abs(ours[t] - offset).max() < TOLERANCE_MM, (t, ours[t], offset)


def test_the_sag_needs_the_hands_inertial_frame(monkeypatch):
  """The check above can fail: with the hand's inertial frame at its origin
  the weld is stiffer and the arm sags 1 mm instead of 3.7 mm."""
  monkeypatch.setattr(arm, "HAND_IPOS", (0.0, 0.0, 0.0))
  ours = _settle_offsets_mm("button-press", (40,))
  assert abs(ours[40][2] - NATIVE_SETTLE_MM["button-press"][40][2]) > 2.0


def test_a_free_hand_does_not_swing():
  config = base.default_config()
  config.hand = "free"
  env = TASKS["button-press"](config)
  assert env.mj_model.njnt < _arm_env("button-press").mj_model.njnt
  qvel = np.asarray(env.settled_hand[1])
  assert np.abs(qvel[:3]).max() < 1e-3


@pytest.mark.parametrize("task", sorted(NATIVE_SIZES))
def test_the_arm_scene_has_the_native_joints(task):
  model = _arm_env(task).mj_model
  assert (model.nq, model.nv) == NATIVE_SIZES[task]
  names = [model.joint(j).name for j in range(len(arm.ARM_JOINTS))]
  assert tuple(names) == arm.ARM_JOINTS
  assert model.dof_damping[:7] == pytest.approx([10.0] * 7)


def test_the_hand_qpos_come_first_and_are_counted():
  """``num_hand_qpos``: the arm's 7 joints (or the free hand's 3 slides) and
  the 2 fingers; the object joints follow (trajectories.py rebuilds states
  from this split)."""
  for hand, count in (("arm", 9), ("free", 5)):
    config = base.default_config()
    config.hand = hand
    env = TASKS["window-open"](config)
    model = env.mj_model
    assert env.num_hand_qpos == count
    assert model.joint("window_slide").qposadr[0] == count
    assert model.joint("l_close").qposadr[0] == count - 1


def test_an_unknown_hand_is_refused():
  config = base.default_config()
  config.hand = "arms"
  with pytest.raises(ValueError, match="hand must be"):
    TASKS["button-press"](config)


def _weld_timeconst(env):
  model = env.mj_model
  (weld,) = [e for e in range(model.neq)
             if model.eq_type[e] == mujoco.mjtEq.mjEQ_WELD]
  return float(model.eq_solref[weld][0])


def test_the_reference_harness_varies_the_arms_weld():
  """``compare.py sensitivity`` changes each side's hand-to-mocap time
  constant; on the arm (the default) each of its variants of ours must
  compile to a weld of another time constant."""
  import importlib.util  # pylint: disable=import-outside-toplevel
  path = os.path.join(os.path.dirname(os.path.dirname(__file__)), "benchmarks",
                      "metaworld_reference", "compare.py")
  spec = importlib.util.spec_from_file_location("mw_compare", path)
  compare = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(compare)
  assert _weld_timeconst(_arm_env("button-press")) == pytest.approx(0.02)
  seen = set()
  for _, overrides in compare.our_variants():
    config = base.default_config()
    for field, value in overrides:
      config[field] = value
    seen.add(round(_weld_timeconst(TASKS["button-press"](config)), 6))
  assert seen == {0.018, 0.02, 0.022}

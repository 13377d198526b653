"""button-press (``sawyer_button_press_v3.py``, ``sawyer_button_press.xml``).

Geometry from ``objects/assets/buttonbox.xml``: the box body sits at the task
vector; the button slides on ``btnbox_joint`` (axis -y, range -0.06..0,
stiffness 0.5 towards springref 0.5, damping 1, armature 0.001, mass 0.01 at
(0, -0.1935, 0)). Colliders (MJX primitives):

* ``btnGeom`` and ``btnGeom45``: the button's front disc (cylinder r 0.043,
  half-length 0.011 at y = -0.183; MJX has no cylinder-box collision) as a
  regular octagonal prism, the union of two square boxes turned 45 degrees
  about the disc's axis, of the disc's area (apothem 0.0418, corners at
  0.0453). A single square of that area reaches 0.054 at its corners, 11 mm
  past the disc, and a learned policy pressed the button there with its
  finger tips, over the top of the round native disc. In the original the
  hand pushes this disc and the disc's back face stops on the box front
  (y = -0.09) after 0.082 m of travel, past the soft joint limit; both
  contacts are kept.
* ``btnbox_col``: one box over the envelope of the four buttonbox boxes
  (x +-0.12, y -0.09..0.114, z +-0.12); the hole they leave for the rod is not
  needed because only the disc and the hand are paired with it.

Every hand collider meets every one of these three, from every side (the
hand stops on the box's top and sides as on its front, as in the original).
"""

import jax.numpy as jnp

from mrn_jax.envs.metaworld import base, rewards, scene

# Obs object position: body('button').xpos + (0, -0.193, 0).
OBJ_OFFSET = (0.0, -0.193, 0.0)
HOLE_OFFSET = (0.0, -0.1, 0.0)  # site 'hole' on body 'box'
BUTTON_START_OFFSET = (0.0, -0.1935, 0.0)  # site 'buttonStart'

_WORLDBODY = """
<body name="box" pos="0 0.9 0.115">
  <geom name="btnbox_col" type="box" pos="0 0.012 0" size="0.12 0.102 0.12"
        rgba="0.7 0.5 0 1"/>
  <site name="buttonStart" pos="0 -0.1935 0" size="0.005" rgba="0 0.8 0 1"/>
  <site name="hole" pos="0 -0.1 0" size="0.005" rgba="0 0.8 0 1"/>
  <body name="button">
    <inertial pos="0 -0.1935 0" mass="0.01" diaginertia="0.001 0.001 0.001"/>
    <joint name="btnbox_joint" type="slide" axis="0 -1 0" range="-0.06 0"
           springref="0.5" stiffness="0.5" damping="1" armature="0.001"/>
    <geom name="btnRod" type="capsule" pos="0 -0.128 0" euler="1.5708 0 0"
          size="0.021 0.039" rgba="0.15 0.15 0.15 1" mass="0"/>
    <geom name="btnGeom" type="box" pos="0 -0.183 0"
          size="0.0418 0.011 0.0418" rgba="0.6 0 0 1" mass="0"/>
    <geom name="btnGeom45" type="box" pos="0 -0.183 0" euler="0 0.7853982 0"
          size="0.0418 0.011 0.0418" rgba="0.6 0 0 1" mass="0"/>
  </body>
</body>
"""

# buttonbox_col contacts (solref 0.01, solimp 0.99 0.99 0.01); the disc's
# stop on the box front needs them stiff, as in the original.
_DISC = ("btnGeom", "btnGeom45")
_PAIRS = (scene.all_hand_pairs(_DISC + ("btnRod", "btnbox_col")) +
          tuple((disc, "btnbox_col", scene.OBJECT_CONTACT) for disc in _DISC) +
          scene.PAD_TABLE_PAIRS)


class ButtonPress(base.SawyerEnv):
  """Press the button in along +y (``SawyerButtonPressEnvV3``)."""

  HAND_INIT_POS = (0.0, 0.4, 0.2)
  TASK_LOW = (-0.1, 0.85, 0.115)
  TASK_HIGH = (0.1, 0.9, 0.115)
  MOVABLE_BODY = "box"

  @classmethod
  def task_model(cls):
    return scene.TaskModel(worldbody=_WORLDBODY, contact_pairs=_PAIRS)

  def _task_info(self, data, task_vector):
    target = self.site_pos(data, "hole")
    start = self.site_pos(data, "buttonStart")
    return {"target_pos": target,
            "obj_to_target_init": jnp.abs(target[1] - start[1])}

  def _object_obs(self, data):
    pos = self.body_pos(data, "button") + jnp.asarray(OBJ_OFFSET)
    return jnp.concatenate([pos, self.body_quat(data, "button"),
                            jnp.zeros(7)])

  def _reward(self, obs, data, info, action):
    """v2 reward: ``2 H(max(obs3, 0), near) + 8 pressed [tcp_to_obj <= .05]``."""
    del action
    obj = obs[4:7]
    tcp = self.tcp_center(data)
    tcp_to_obj = jnp.linalg.norm(obj - tcp)
    tcp_to_obj_init = jnp.linalg.norm(obj - info["init_tcp"])
    obj_to_target = jnp.abs(info["target_pos"][1] - obj[1])
    tcp_closed = jnp.maximum(obs[3], 0.0)
    near_button = rewards.tolerance(tcp_to_obj, (0.0, 0.05), tcp_to_obj_init)
    button_pressed = rewards.tolerance(obj_to_target, (0.0, 0.005),
                                       info["obj_to_target_init"])
    reward = 2.0 * rewards.hamacher_product(tcp_closed, near_button)
    reward = reward + jnp.where(tcp_to_obj <= 0.05, 8.0 * button_pressed, 0.0)
    success = (obj_to_target <= 0.02).astype(jnp.float32)
    terms = {"near_object": (tcp_to_obj <= 0.05).astype(jnp.float32),
             "grasp_reward": near_button, "in_place_reward": button_pressed,
             "obj_to_target": obj_to_target}
    return reward, success, terms

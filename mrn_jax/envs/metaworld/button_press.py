"""button-press (``sawyer_button_press_v3.py``, ``sawyer_button_press.xml``).

Geometry from ``objects/assets/buttonbox.xml``: the box body sits at the task
vector; the button slides on ``btnbox_joint`` (axis -y, range -0.06..0,
stiffness 0.5 towards springref 0.5, damping 1, armature 0.001, mass 0.01 at
(0, -0.1935, 0)). Colliders (MJX primitives; MJX has no cylinder-box
collision):

* ``btnGeom``, ``btnGeom45``, ``btnGeom90``, ``btnGeom135``: the button's
  front disc (cylinder r 0.043, half-length 0.011 at y = -0.183) as a
  regular octagonal prism of apothem 0.0418 (corners at 0.0453), the union
  of four boxes of half-size 0.0418 x 0.011 x 0.0173 (0.0418 tan 22.5 deg)
  turned 0, 45, 90 and 135 deg about the disc's axis. Its highest point is
  0.0418 above the disc's centre, inside the round disc's 0.043. (Two
  squares turned 45 deg make an eight-pointed star whose points reach
  0.059, where a learned policy's finger tips catch them above the round
  disc.) In the original the hand pushes this disc and the disc's back face
  stops on the box front (y = -0.09) after 0.082 m of travel, past the soft
  joint limit; both contacts are kept.
* ``btnCollarTop``, ``btnCollarBottom`` (on the button) against
  ``btnbox_holeTop``, ``btnbox_holeBottom`` (on the box): the original's
  collar, a second cylinder (r 0.026, y -0.166 +- 0.008), is 2 mm taller
  than the housing's hole for the rod (z +- 0.024). At 0.068 m of travel
  its back face meets the box front, a stiff stop for 2 mm (normal along
  y); then it slides on squeezed between the hole's top and bottom (normal
  along z, friction 1), so a gentle push stops short of success (0.0735 m).
  Here the collar's rim where it overlaps the hole's edges is two thin
  boxes (half 0.01 x 0.008 x 0.004 at z +- 0.022, reaching +- 0.026), and
  the housing above and below the hole is two boxes (half 0.12 x 0.102 x
  0.048 at z +- 0.072). Each collar box meets its housing box and the
  hand (which reaches the rod between the disc and the box front). The
  housing boxes lie inside ``btnbox_col``, which the hand meets first, so
  they are not paired with the hand (that would double its contact with the
  box); they are in ``HOUSING_GROUP``, not drawn by default.
* ``btnbox_col``: one box over the envelope of the four buttonbox boxes
  (x +-0.12, y -0.09..0.114, z +-0.12); the hand and the disc meet it.

Every hand collider meets the disc, the collar, the rod and ``btnbox_col``,
from every side (the hand stops on the box's top and sides as on its front, as in the
original).
"""

import jax.numpy as jnp

from mrn_jax.envs.metaworld import base, rewards, scene

# Obs object position: body('button').xpos + (0, -0.193, 0).
OBJ_OFFSET = (0.0, -0.193, 0.0)
HOLE_OFFSET = (0.0, -0.1, 0.0)  # site 'hole' on body 'box'
BUTTON_START_OFFSET = (0.0, -0.1935, 0.0)  # site 'buttonStart'

# Geom group of colliders inside another collider that the hand meets: they
# collide only with their own object partners, and are not drawn by default.
HOUSING_GROUP = 3

_WORLDBODY = f"""
<body name="box" pos="0 0.9 0.115">
  <geom name="btnbox_col" type="box" pos="0 0.012 0" size="0.12 0.102 0.12"
        rgba="0.7 0.5 0 1"/>
  <geom name="btnbox_holeTop" type="box" pos="0 0.012 0.072"
        size="0.12 0.102 0.048" group="{HOUSING_GROUP}" rgba="0.7 0.5 0 1"/>
  <geom name="btnbox_holeBottom" type="box" pos="0 0.012 -0.072"
        size="0.12 0.102 0.048" group="{HOUSING_GROUP}" rgba="0.7 0.5 0 1"/>
  <site name="buttonStart" pos="0 -0.1935 0" size="0.005" rgba="0 0.8 0 1"/>
  <site name="hole" pos="0 -0.1 0" size="0.005" rgba="0 0.8 0 1"/>
  <body name="button">
    <inertial pos="0 -0.1935 0" mass="0.01" diaginertia="0.001 0.001 0.001"/>
    <joint name="btnbox_joint" type="slide" axis="0 -1 0" range="-0.06 0"
           springref="0.5" stiffness="0.5" damping="1" armature="0.001"/>
    <geom name="btnCollarTop" type="box" pos="0 -0.166 0.022"
          size="0.01 0.008 0.004" rgba="0.15 0.15 0.15 1" mass="0"/>
    <geom name="btnCollarBottom" type="box" pos="0 -0.166 -0.022"
          size="0.01 0.008 0.004" rgba="0.15 0.15 0.15 1" mass="0"/>
    <geom name="btnRod" type="capsule" pos="0 -0.128 0" euler="1.5708 0 0"
          size="0.021 0.039" rgba="0.15 0.15 0.15 1" mass="0"/>
    <geom name="btnGeom" type="box" pos="0 -0.183 0" euler="0 0.0000000 0"
          size="0.0418 0.011 0.01731" rgba="0.6 0 0 1" mass="0"/>
    <geom name="btnGeom45" type="box" pos="0 -0.183 0" euler="0 0.7853982 0"
          size="0.0418 0.011 0.01731" rgba="0.6 0 0 1" mass="0"/>
    <geom name="btnGeom90" type="box" pos="0 -0.183 0" euler="0 1.5707963 0"
          size="0.0418 0.011 0.01731" rgba="0.6 0 0 1" mass="0"/>
    <geom name="btnGeom135" type="box" pos="0 -0.183 0" euler="0 2.3561945 0"
          size="0.0418 0.011 0.01731" rgba="0.6 0 0 1" mass="0"/>
  </body>
</body>
"""

# buttonbox_col contacts (solref 0.01, solimp 0.99 0.99 0.01); the disc's
# stop on the box front and the collar's on the hole's edges need them
# stiff, as in the original.
_DISC = ("btnGeom", "btnGeom45", "btnGeom90", "btnGeom135")
_COLLAR = (("btnCollarTop", "btnbox_holeTop"),
           ("btnCollarBottom", "btnbox_holeBottom"))
_PAIRS = (scene.all_hand_pairs(_DISC + ("btnRod", "btnbox_col")) +
          tuple((disc, "btnbox_col", scene.OBJECT_CONTACT) for disc in _DISC) +
          scene.PAD_TABLE_PAIRS +
          tuple((c, h, scene.OBJECT_CONTACT) for c, h in _COLLAR) +
          scene.all_hand_pairs(tuple(c for c, _ in _COLLAR)))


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

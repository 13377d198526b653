"""window-open (``sawyer_window_open_v3.py``, ``sawyer_window_horizontal.xml``).

Geometry from ``objects/assets/window_horiz.xml``: body ``window`` at the task
vector; the sash ``windowb_a`` slides on ``window_slide`` (axis x, range
0..0.2, damping 2, armature 0.001), mass 0.638 with the original's inertia;
site ``handleOpenStart`` at (-0.04, -0.095, 0) on the sash. Colliders (MJX
primitives, the original's sizes):

* the handle: vertical bar capsule (-0.014, -0.095, 0), r 0.008, half 0.045,
  and the two arms along y at z = +-0.045 (r 0.008, half 0.035);
* the sash (``windowb_a``) and the fixed pane (``windowb_b``) as in the
  original: two stiles, two rails, the glass 6 mm behind their front face and
  a glazing bar across the middle (boxes of the original's sizes). The two
  handle-mount bosses (cylinders 6 mm deep, behind the handle's arms) are
  left out: MJX has no cylinder-box collision;
* the frame: two posts and two rails. The sash stops where its right stile
  meets ``window_post_r`` (q = 0.201, 1 mm past the slide's limit), a stiff
  object contact. The limit alone (MuJoCo's default solref 0.02) gives way
  under the hand's weld: a full +x push held the sash at q = 0.267, where
  the original stops at 0.203.

Every hand collider meets every one of these, from every side.

Quirk not reproduced: the original reads ``window_handle_pos_init`` from the
site before ``mj_forward``, i.e. from the previous placement; with a frozen
task vector (MT1's usual setting) that equals the current one, which is what
is used here. It only enters the reach margin.
"""

import jax.numpy as jnp

from mrn_jax.envs.metaworld import base, rewards, scene

TARGET_OFFSET = (0.2, 0.0, 0.0)  # target = obj_init_pos + this
TARGET_RADIUS = 0.05  # SawyerXYZEnv.TARGET_RADIUS
HANDLE_RADIUS = 0.02

_WORLDBODY_TEMPLATE = """
<body name="window" pos="-0.1 0.785 0.16">
  <geom name="window_post_l" type="box" pos="-0.216 0 0"
        size="0.015 0.03 0.181" rgba="0.6 0.1 0.1 1"/>
  <geom name="window_post_r" type="box" pos="0.216 0 0"
        size="0.015 0.03 0.181" rgba="0.6 0.1 0.1 1"/>
  <geom name="window_rail_top" type="box" pos="0 0 0.166"
        size="0.201 0.03 0.015" rgba="0.6 0.1 0.1 1"/>
  <geom name="window_rail_bottom" type="box" pos="0 0 -0.166"
        size="0.201 0.03 0.015" rgba="0.6 0.1 0.1 1"/>
  <body name="windowb_a">
    <inertial pos="-0.08676913 -0.01886872 0" mass="0.6377869"
              diaginertia="0.00946201 0.0062119 0.00368036"/>
    <joint name="window_slide" type="slide" axis="1 0 0" range="0 0.2"
           damping="2" armature="0.001"/>
    <geom name="window_handle" type="capsule" pos="-0.014 -0.095 0"
          size="0.008 0.045" rgba="1 1 1 1" mass="0"/>
    <geom name="window_handle_top" type="capsule" pos="-0.014 -0.06 0.045"
          euler="1.5708 0 0" size="0.008 0.035" rgba="1 1 1 1" mass="0"/>
    <geom name="window_handle_bottom" type="capsule" pos="-0.014 -0.06 -0.045"
          euler="1.5708 0 0" size="0.008 0.035" rgba="1 1 1 1" mass="0"/>
    {sash}
    <site name="handleOpenStart" pos="-0.04 -0.095 0" size="0.005"
          rgba="1 0 0 1"/>
    <site name="handleCloseStart" pos="0.01 -0.095 0" size="0.005"
          rgba="0 1 0 1"/>
  </body>
  <body name="windowb_b" pos="0.1 0.013 0">
    {fixed_pane}
  </body>
</body>
"""



def _pane(prefix, x, half_length, stiles, y, attrs=""):
  """One pane's colliders as the original's: the stiles ``((side, x, half
  width), ...)`` at full height; two rails; the glass 5 mm and a glazing
  bar 9 mm in front (-y) of the stiles' centre plane ``y``, each
  ``half_length`` long about ``x``. Returns the MJCF and the geom names."""
  geoms = [(f"{prefix}_stile_{side}", (sx, y, 0.0), (half_width, 0.012, 0.15))
           for side, sx, half_width in stiles]
  geoms += [(f"{prefix}_rail_top", (x, y, 0.14), (half_length, 0.012, 0.01)),
            (f"{prefix}_rail_bottom", (x, y, -0.14),
             (half_length, 0.012, 0.01)),
            (f"{prefix}_glass", (x, y - 0.005, 0.0), (half_length, 0.001, 0.13)),
            (f"{prefix}_bar", (x, y - 0.009, 0.0), (half_length, 0.003, 0.005))]
  vec = lambda v: " ".join(f"{c:.10g}" for c in v)
  xml = "\n    ".join(
      f'<geom name="{name}" type="box" pos="{vec(pos)}" size="{vec(size)}" '
      f'rgba="{"0.7 0.8 0.9 0.4" if name.endswith("glass") else "0.6 0.1 0.1 1"}"'
      f'{attrs}/>' for name, pos, size in geoms)
  return xml, tuple(name for name, _, _ in geoms)


_SASH_XML, _SASH_GEOMS = _pane("window_sash", -0.104, 0.076,
                               (("r", -0.014, 0.014), ("l", -0.19, 0.01)),
                               -0.013,
                               ' mass="0"')
_FIXED_PANE_XML, _FIXED_PANE_GEOMS = _pane("window_fixed", 0.0, 0.08,
                                           (("l", -0.09, 0.01), ("r", 0.09, 0.01)),
                                           0.0)
_WORLDBODY = _WORLDBODY_TEMPLATE.format(sash=_SASH_XML,
                                        fixed_pane=_FIXED_PANE_XML)
_HANDLE_GEOMS = ("window_handle", "window_handle_top", "window_handle_bottom")
_FRAME_GEOMS = ("window_post_l", "window_post_r", "window_rail_top",
                "window_rail_bottom")
# The sash's stop: its right stile meets the frame's right post at q = 0.201.
_SASH_STOP = (("window_sash_stile_r", "window_post_r", scene.OBJECT_CONTACT),)
_PAIRS = (scene.all_hand_pairs(_HANDLE_GEOMS + _SASH_GEOMS +
                               _FIXED_PANE_GEOMS + _FRAME_GEOMS) +
          _SASH_STOP + scene.PAD_TABLE_PAIRS)


class WindowOpen(base.SawyerEnv):
  """Slide the window open along +x (``SawyerWindowOpenEnvV3``)."""

  HAND_INIT_POS = (0.0, 0.4, 0.2)
  TASK_LOW = (-0.1, 0.7, 0.16)
  TASK_HIGH = (0.1, 0.9, 0.16)
  MOVABLE_BODY = "window"

  @classmethod
  def task_model(cls):
    return scene.TaskModel(worldbody=_WORLDBODY, contact_pairs=_PAIRS)

  def _task_info(self, data, task_vector):
    # window_handle_pos_init: the handle with the window at task_vector and
    # the sash closed (see the module docstring on the original's quirk).
    return {"target_pos": task_vector + jnp.asarray(TARGET_OFFSET),
            "obj_init_pos": task_vector,
            "handle_init": self.site_pos(data, "handleOpenStart")}

  def _object_obs(self, data):
    return jnp.concatenate([self.site_pos(data, "handleOpenStart"),
                            jnp.zeros(11)])

  def _reward(self, obs, data, info, action):
    """v2 reward: ``10 H(reach, in_place)``."""
    del action
    obj = self.site_pos(data, "handleOpenStart")
    tcp = self.tcp_center(data)
    target = info["target_pos"]
    target_to_obj = jnp.abs(obj[0] - target[0])
    target_to_obj_init = jnp.abs(info["obj_init_pos"][0] - target[0])
    in_place = rewards.tolerance(
        target_to_obj, (0.0, TARGET_RADIUS),
        jnp.abs(target_to_obj_init - TARGET_RADIUS))
    tcp_to_obj = jnp.linalg.norm(obj - tcp)
    tcp_to_obj_init = jnp.linalg.norm(info["handle_init"] - info["init_tcp"])
    reach = rewards.tolerance(tcp_to_obj, (0.0, HANDLE_RADIUS),
                              jnp.abs(tcp_to_obj_init - HANDLE_RADIUS))
    reward = 10.0 * rewards.hamacher_product(reach, in_place)
    success = (target_to_obj <= TARGET_RADIUS).astype(jnp.float32)
    terms = {"near_object": (tcp_to_obj <= 0.05).astype(jnp.float32),
             "grasp_reward": reach, "in_place_reward": in_place,
             "obj_to_target": target_to_obj}
    return reward, success, terms

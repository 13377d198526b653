"""drawer-open (``sawyer_drawer_open_v3.py``, ``sawyer_drawer.xml``).

Geometry from ``objects/assets/drawer.xml``: body ``drawer`` at the task
vector; ``drawercase_link`` at (0, 0, 0.084) (static); ``drawer_link`` at
(0, -0.01, 0.006) in the case on slide ``goal_slidey`` (axis y, range
-0.16..0, damping 2, armature 0.001), mass 0.38 with the original's inertia.
Colliders (MJX primitives):

* ``drawer_handle``: the handle bar, capsule r 0.009 half-length 0.05 along x
  at y = -0.15 (as in the original), and the two handle side capsules
  (r 0.009, half 0.03 along y at x = +-0.05, y = -0.12);
* ``drawer_front``: the drawer's front wall box (0, -0.082, 0.008),
  half (0.1, 0.008, 0.052);
* ``drawercase_col``: one box over the case's envelope (x +-0.118, y +-0.1,
  z +-0.084), for the hand running into the case.
"""

import jax.numpy as jnp

from mrn_jax.envs.metaworld import base, rewards, scene

OBJ_OFFSET = (0.0, -0.16, 0.0)  # obs: body('drawer_link').xpos + offset
MAX_DIST = 0.2  # maxDist
TARGET_OFFSET = (0.0, -0.16 - MAX_DIST, 0.09)  # target = obj_init_pos + this

_WORLDBODY = """
<body name="drawer" pos="0 0.9 0">
  <body name="drawercase_link" pos="0 0 0.084">
    <geom name="drawercase_col" type="box" size="0.118 0.1 0.084"
          rgba="0.8 0.7 0.55 1" mass="0"/>
    <body name="drawer_link" pos="0 -0.01 0.006">
      <inertial pos="0 -0.06157895 -0.00210526" mass="0.38"
                diaginertia="0.00392953 0.00274959 0.00170839"/>
      <joint name="goal_slidey" type="slide" axis="0 1 0" range="-0.16 0"
             damping="2" armature="0.001"/>
      <geom name="drawer_front" type="box" pos="0 -0.082 0.008"
            size="0.1 0.008 0.052" rgba="0.9 0.85 0.7 1" mass="0"/>
      <geom name="drawer_handle" type="capsule" pos="0 -0.15 0"
            euler="0 1.5708 0" size="0.009 0.05" rgba="1 1 1 1" mass="0"/>
      <geom name="drawer_handle_l" type="capsule" pos="-0.05 -0.12 0"
            euler="1.5708 0 0" size="0.009 0.03" rgba="1 1 1 1" mass="0"/>
      <geom name="drawer_handle_r" type="capsule" pos="0.05 -0.12 0"
            euler="1.5708 0 0" size="0.009 0.03" rgba="1 1 1 1" mass="0"/>
    </body>
  </body>
</body>
"""

# Every hand collider meets the handle (bar and sides), the front wall and
# the case, from every side.
_PAIRS = (scene.all_hand_pairs(("drawer_handle", "drawer_handle_l",
                                "drawer_handle_r", "drawer_front",
                                "drawercase_col")) +
          scene.PAD_TABLE_PAIRS)


class DrawerOpen(base.SawyerEnv):
  """Pull the drawer open along -y (``SawyerDrawerOpenEnvV3``)."""

  HAND_INIT_POS = (0.0, 0.6, 0.2)
  TASK_LOW = (-0.1, 0.9, 0.0)
  TASK_HIGH = (0.1, 0.9, 0.0)
  MOVABLE_BODY = "drawer"

  @classmethod
  def task_model(cls):
    return scene.TaskModel(worldbody=_WORLDBODY, contact_pairs=_PAIRS)

  def _task_info(self, data, task_vector):
    # The drawer joint is not reset by the original's reset_model; after
    # mj_resetData and the hand reset it is at rest at 0, as here.
    return {"target_pos": task_vector + jnp.asarray(TARGET_OFFSET)}

  def _object_obs(self, data):
    pos = self.body_pos(data, "drawer_link") + jnp.asarray(OBJ_OFFSET)
    return jnp.concatenate([pos, self.body_quat(data, "drawer_link"),
                            jnp.zeros(7)])

  def _reward(self, obs, data, info, action):
    """v2 reward: ``5 (caging + opening)``; caging uses the hand, not the TCP."""
    del data, action
    hand, handle = obs[0:3], obs[4:7]
    target = info["target_pos"]
    handle_error = jnp.linalg.norm(handle - target)
    opening = rewards.tolerance(handle_error, (0.0, 0.02), MAX_DIST)
    handle_pos_init = target + jnp.array([0.0, MAX_DIST, 0.0])
    scale = jnp.array([3.0, 3.0, 1.0])
    gripper_error = (handle - hand) * scale
    gripper_error_init = (handle_pos_init - info["init_tcp"]) * scale
    caging = rewards.tolerance(jnp.linalg.norm(gripper_error), (0.0, 0.01),
                               jnp.linalg.norm(gripper_error_init))
    reward = 5.0 * (caging + opening)
    success = (handle_error <= 0.03).astype(jnp.float32)
    terms = {"near_object": (jnp.linalg.norm(handle - hand) <= 0.03).astype(
        jnp.float32), "grasp_reward": caging, "in_place_reward": opening,
             "obj_to_target": handle_error}
    return reward, success, terms

"""``point_probe``: a pure-JAX probe task with a known optimum (no physics).

A point in the plane moves by ``0.1 · action`` per step (actions in [−1, 1]²)
and is rewarded ``−‖x − goal‖`` with the goal fixed at the origin; it starts
uniformly in [−1, 1]². The optimal policy heads straight to the goal and
stays there (return → 0 after the first steps), a random policy drifts and
loses ≈ 0.8 per step; the task compiles in seconds, so the trainer's
end-to-end tests use it. Observation: (x, y). ``metrics["success"]`` is 1
while the point is within ``SUCCESS_RADIUS`` of the goal (evaluation tests).
"""

import jax
import jax.numpy as jnp
from ml_collections import config_dict
from mujoco_playground._src import mjx_env

from mrn_jax.envs import registry

STEP_SIZE = 0.1
SUCCESS_RADIUS = 0.05


def default_config() -> config_dict.ConfigDict:
  return config_dict.create(ctrl_dt=1.0, sim_dt=1.0, episode_length=50,
                            action_repeat=1)


class PointProbe(mjx_env.MjxEnv):
  """The probe task (Playground's interface; ``data`` is the position)."""

  def reset(self, rng):
    position = jax.random.uniform(rng, (2,), minval=-1.0, maxval=1.0)
    return mjx_env.State(position, position, jnp.zeros(()), jnp.zeros(()),
                         {"success": jnp.zeros(())}, {})

  def step(self, state, action):
    position = state.data + STEP_SIZE * jnp.clip(action, -1.0, 1.0)
    distance = jnp.linalg.norm(position)
    success = (distance < SUCCESS_RADIUS).astype(jnp.float32)
    return state.replace(data=position, obs=position, reward=-distance,
                         metrics={"success": success},
                         done=jnp.zeros(()))  # never terminates

  @property
  def xml_path(self):
    return ""

  @property
  def action_size(self):
    return 2

  @property
  def mj_model(self):
    raise NotImplementedError("point_probe has no MuJoCo model")

  @property
  def mjx_model(self):
    raise NotImplementedError("point_probe has no MuJoCo model")


registry.register("point_probe", PointProbe, default_config, family="probe")

"""No batched LAPACK where jaxlib 0.10.2 could deadlock its CPU pool.

Everything here lowers programs (no XLA compile of an MJX env), so it is
cheap; see ``mrn_jax/lapack_check.py`` for the rule it checks.
"""

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from experiments.configs import mrn
from mrn_jax import lapack_check
from mrn_jax import train
from mrn_jax.rl import orthogonal
from mrn_jax.rl import sac as sac_lib

# Module-scoped fixtures: keep this file on one xdist worker.
pytestmark = pytest.mark.xdist_group("lapack")


@pytest.mark.parametrize("shape,column_axis", [
    ((64, 64), -1), ((100, 37), -1), ((37, 100), -1), ((256, 256), -1),
    ((3, 4, 5), -1), ((6, 2, 5), 0), ((1, 9), -1), ((9, 1), -1)])
def test_init_equals_flax(shape, column_axis):
  key = jax.random.key(3)
  ours = jax.jit(orthogonal.orthogonal(column_axis=column_axis),
                 static_argnums=1)(key, shape)
  flax_init = nn.initializers.orthogonal(column_axis=column_axis)(key, shape)
  assert ours.shape == shape and ours.dtype == jnp.float32
  np.testing.assert_allclose(ours, flax_init, atol=1e-4)


def test_init_is_orthogonal_at_1024_and_under_vmap():
  init = orthogonal.orthogonal(scale=2.0)
  q = jax.jit(init, static_argnums=1)(jax.random.key(0), (1024, 1024)) / 2
  np.testing.assert_allclose(q.T @ q, np.eye(1024), atol=1e-4)
  keys = jax.random.split(jax.random.key(1), 3)
  batched = jax.jit(jax.vmap(lambda k: init(k, (48, 20))))(keys)
  for k, b in zip(keys, batched):  # unbatched flax: no batched LAPACK here
    np.testing.assert_allclose(
        b, nn.initializers.orthogonal(2.0)(k, (48, 20)), atol=1e-4)


def test_a_dense_layer_traces_its_init_once_per_shape(monkeypatch):
  """flax's ``apply`` evaluates each parameter's initializer again, under
  ``jax.eval_shape``, to check its shape; the QR's loops must be traced once
  per shape, not once per layer call of every traced program."""
  panels = []
  real_panel = orthogonal._panel
  monkeypatch.setattr(orthogonal, "_panel",
                      lambda *a: panels.append(1) or real_panel(*a))
  layer = nn.Dense(13, kernel_init=orthogonal.orthogonal())  # a fresh shape
  x = jnp.ones((2, 29))
  params = layer.init(jax.random.key(0), x)
  for _ in range(3):
    jax.make_jaxpr(layer.apply)(params, x)
  assert len(panels) == 1


def test_fanout_calls_flags_batched_qr_only():
  batched = jax.jit(jnp.linalg.qr).lower(jnp.ones((2, 256, 256))).as_text()
  single = jax.jit(jnp.linalg.qr).lower(jnp.ones((256, 256))).as_text()
  flagged = lapack_check.fanout_calls(batched)
  assert len(flagged) == 2 and "geqrf" in flagged[0] and "orgqr" in flagged[1]
  assert len(lapack_check.lapack_calls(single)) == 2
  assert lapack_check.fanout_calls(single) == []
  assert lapack_check.fanout_calls(batched, num_threads=1) == []
  # Small batched Cholesky (MJX's size) stays below the 2e5 FLOP threshold.
  chol = jax.jit(jnp.linalg.cholesky).lower(jnp.ones((64, 12, 12))).as_text()
  assert lapack_check.lapack_calls(chol) and not lapack_check.fanout_calls(chol)


def _sac_programs(sac):
  key = jax.random.key(0)
  keys = jax.random.split(key, 2)
  state = jax.eval_shape(sac.init, key)
  states = jax.eval_shape(jax.vmap(sac.init), keys)
  return {
      "init_critic": jax.jit(sac.init_critic).lower(key),
      "reset_critic": jax.jit(sac.reset_critic).lower(state, key),
      "vmap_init_critic": jax.jit(jax.vmap(sac.init_critic)).lower(keys),
      "vmap_reset_critic": jax.jit(jax.vmap(sac.reset_critic)).lower(
          states, keys),
      "vmap_init": jax.jit(jax.vmap(sac.init)).lower(keys),
  }


def test_sac_init_and_reset_call_no_lapack():
  sac = sac_lib.make_sac(17, 6, hidden_sizes=(256, 256))
  for name, lowered in _sac_programs(sac).items():
    assert lapack_check.lapack_calls(lowered.as_text()) == [], name


@pytest.fixture(scope="module")
def probe_trainer():
  c = mrn.get_config("probe")
  trainer = train.make_trainer(c)
  ts = jax.eval_shape(trainer.init_state, jax.random.key(0))
  return trainer, ts


def test_probe_trainer_programs_have_no_fanout_lapack(probe_trainer):
  trainer, ts = probe_trainer
  key = jax.random.key(1)
  programs = {
      "train_chunk": trainer.train_chunk.lower(ts),
      "evaluate": trainer.evaluate.lower(ts.sac.actor_params, key),
      "feedback": trainer.reward_phases.feedback.lower(ts, key, jnp.asarray(True)),
  }
  for name, lowered in programs.items():
    assert lapack_check.fanout_calls(lowered.as_text()) == [], name


def test_many_mjx_envs_step_in_groups_that_do_not_fan_out():
  # quadruped_walk: nv = 22, so 64 envs' batched Cholesky (22³/3 FLOP each)
  # would be split; the registry steps them as 2 groups of 32.
  from mrn_jax import envs
  from mrn_jax.envs import wrappers
  env = envs.make("quadruped_walk", num_envs=64)
  grouped = env.env  # under the auto-reset
  assert grouped.group_size == 32
  state = jax.eval_shape(grouped.reset, jax.random.PRNGKey(0))
  action = jnp.zeros((64, env.action_size))
  assert not lapack_check.fanout_calls(
      jax.jit(grouped.step).lower(state, action).as_text())
  one_vmap = wrappers.VmapWrapper(grouped.env, 64)  # what it replaces
  assert lapack_check.fanout_calls(
      jax.jit(one_vmap.step).lower(state, action).as_text())


def test_grouped_envs_step_like_one_vmap():
  from mrn_jax import envs
  from mrn_jax.envs import wrappers
  single = envs.make("point_probe", episode_length=3)
  whole = wrappers.VmapWrapper(single, 4)
  grouped = wrappers.VmapWrapper(single, 4, group_size=2)
  with pytest.raises(ValueError, match="must divide"):
    wrappers.VmapWrapper(single, 4, group_size=3)
  key = jax.random.PRNGKey(0)
  action = jnp.linspace(-1, 1, 8).reshape(4, 2)
  a, b = whole.reset(key), grouped.reset(key)
  for _ in range(4):  # across the time limit
    a, b = whole.step(a, action), grouped.step(b, action)
    jax.tree.map(lambda x, y: np.testing.assert_allclose(x, y, atol=1e-6),
                 a, b)

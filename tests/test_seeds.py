"""Many seeds in one program (``num_seeds``): each seed's run equals a
separate run of that seed."""

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from experiments.configs import mrn
from mrn_jax import chunks, envs, seeds, train

import conftest

XDIST_GROUP = "seeds"  # tests/test_devices.py runs this file's config
pytestmark = pytest.mark.xdist_group(XDIST_GROUP)

NUM_SEEDS, CHUNK = 2, 100


# What this file's runs change in MRN's probe config. tests/test_devices.py
# launches the same config through the CLI, so they share compiled programs.
PROBE_CHANGES = {
    "num_envs": 2, "update_to_data": 0.5,  # one update per vectorised step
    "num_train_steps": 6 * CHUNK, "log_frequency": CHUNK, "batch_size": 16,
    "reward.max_feedback": 12,  # sessions at 200, 300, 400: 5 + 5 + 2 labels
    "meta.num_meta_steps": 50,
    # f32 matmuls: with bf16 ('auto' on a CPU with native bf16), a last-bit
    # difference of an f32 input can round to a different bf16 value (2⁻⁸
    # relative), and the runs drift apart by ~1e-2 instead of ~1e-6.
    "sac.matmul_dtype": "float32"}


def _config(num_seeds, seed=3):
  c = mrn.get_config("probe")
  c.update_from_flattened_dict(PROBE_CHANGES)
  c.seed = seed
  c.num_seeds = num_seeds
  return c


def _drive(trainer, ts):
  """The train loop's chunks and sessions, recording host metrics."""
  rows = []
  for step in range(0, trainer.config.num_train_steps, CHUNK):
    ts, extra = trainer.reward_phases.before_chunk(ts, step)
    ts, metrics = trainer.train_chunk(ts)
    rows.append([{**m, **e} for m, e in zip(
        chunks.host_metrics(metrics, trainer.num_seeds), extra)])
  return ts, rows + [trainer.run_eval(ts, trainer.config.num_train_steps)]


def make_runs():
  """``(seeded trainer, (state, rows), (state, rows))``: the 2-seed run in
  one program and the second seed's separate run, each driven by
  :func:`_drive` (``rows``: one list of per-seed dicts per chunk, then the
  final evaluation's)."""
  seeded = train.make_trainer(_config(NUM_SEEDS))
  together = _drive(seeded, seeded.init_run_state())
  # The separate run of the second seed (a config with seed 4): the first
  # seed's would check the same thing once more, for another compile.
  single = train.make_trainer(_config(1, seeded.seeds[1]))
  return seeded, together, _drive(single, single.init_run_state())


def test_seeded_run_keeps_a_seed_axis_and_shares_the_step(seeds_runs):
  seeded, (ts, _), _ = seeds_runs
  assert seeded.seeds == [3, 4]
  assert ts.env_steps.shape == ()
  assert int(ts.env_steps) == 6 * CHUNK
  assert ts.sac.num_updates.shape == (NUM_SEEDS,)
  assert ts.pbrl.total_feedback.tolist() == [12, 12]


def test_each_seed_equals_its_separate_run(seeds_runs):
  """Within float tolerance, not bit for bit: under vmap XLA compiles each
  seed's matmuls and reductions as batched kernels, which round differently
  in the last bit (stored observations differ by ~5e-7 after 600 steps,
  metrics by up to ~6e-5). Every discrete decision (queries, labels,
  phases, bilevel steps) comes out the same."""
  _, (ts, rows), (ts_alone, rows_alone) = seeds_runs
  mine = seeds.unstack(ts, 1)
  np.testing.assert_array_equal(mine.pbrl.prefs.label,
                                ts_alone.pbrl.prefs.label)
  for a, b in zip(jax.tree.leaves(mine), jax.tree.leaves(ts_alone)):
    np.testing.assert_allclose(np.asarray(a, np.float64),
                               np.asarray(b, np.float64), rtol=1e-3,
                               atol=1e-4)
  for together, alone in zip(rows, rows_alone):
    assert set(together[1]) == set(alone[0])
    for key, value in alone[0].items():
      np.testing.assert_allclose(together[1][key], value, rtol=1e-3,
                                 atol=1e-4, err_msg=key)
  # The two seeds really are different runs.
  other = seeds.unstack(ts, 0)
  assert not np.allclose(other.sac.log_alpha, mine.sac.log_alpha)
  assert not np.array_equal(other.pbrl.prefs.obs0, mine.pbrl.prefs.obs0)


def test_a_seed_without_labels_left_skips_its_session_and_bilevel_steps(
    seeds_runs):
  seeded, (ts, _), _ = seeds_runs
  spent = jnp.array([2, 12])  # seed 3 has 10 labels left, seed 4 none
  ts = jax.tree.map(jnp.copy, ts)  # the calls below donate their input
  ts = ts.replace(env_steps=jnp.asarray(2 * CHUNK, ts.env_steps.dtype),
                  pbrl=ts.pbrl.replace(total_feedback=spent))
  before = jax.tree.map(np.asarray, jax.device_get(ts))
  ts, extra = seeded.reward_phases.before_chunk(ts, 2 * CHUNK)
  assert extra[1] == {} and extra[0]["pbrl/labelled"] == 5
  assert ts.pbrl.total_feedback.tolist() == [7, 12]
  for a, b in zip(jax.tree.leaves(seeds.unstack(ts, 1)),
                  jax.tree.leaves(seeds.unstack(before, 1))):
    np.testing.assert_array_equal(a, b)  # seed 4 untouched
  # Steps 200-300: a bilevel step at 250 (200 is the first session's step).
  ts, metrics = seeded.train_chunk(ts)
  per_seed = chunks.host_metrics(metrics, NUM_SEEDS)
  assert per_seed[0]["meta/steps"] == 1
  assert per_seed[1]["meta/steps"] == 0
  assert "meta/outer_loss" not in per_seed[1]


def test_train_writes_one_row_per_seed_and_tensorboard_per_seed(tmp_path):
  from experiments.configs import sac
  from mrn_jax import logger
  config = sac.get_config("probe")
  config.num_train_steps, config.log_frequency = 200, 100
  config.eval_frequency, config.num_seed_steps = 200, 100
  config.seed, config.num_seeds = 7, 3
  final = train.train(config, str(tmp_path))
  rows = logger.read_metrics(str(tmp_path))
  assert [(int(r["step"]), int(r["seed"])) for r in rows] == [
      (step, seed) for step in (0, 100, 200) for seed in (7, 8, 9)]
  for seed in (7, 8, 9):
    assert os.listdir(tmp_path / "tb" / f"seed_{seed}")
  last = [float(r["eval/episode_return"]) for r in rows[-3:]]
  assert len(set(last)) == 3  # three different runs
  np.testing.assert_allclose(final["eval/episode_return"], np.mean(last),
                             rtol=1e-6)


def _close(a, b, what):
  np.testing.assert_allclose(np.asarray(a, np.float64),
                             np.asarray(b, np.float64), rtol=1e-3, atol=1e-4,
                             err_msg=what)


def test_seed_and_env_axes_over_two_devices_match_one_device(seeds_runs,
                                                           tmp_path):
  """The same two runs in a process with 2 host devices: the 2 seeds split
  over them, and the single seed's 2 envs split over them (its SAC, buffer
  and reward model replicated). Every leaf of the final states and every
  logged value match the one-device runs within the tolerance above, with
  every label the same. Not bit for bit: a device's half of a vmapped
  program is compiled for a batch of 1, and XLA's kernels for a batch of 1
  and of 2 round differently in the last bit."""
  import json
  import subprocess
  import sys
  root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
  env = dict(os.environ, JAX_PLATFORMS="cpu",
             XLA_FLAGS=conftest.xla_flags_with_devices(2))
  env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
  subprocess.run([sys.executable, os.path.join(root, "tests",
                                               "device_checks.py"),
                  str(tmp_path)], check=True, cwd=root, env=env, timeout=900)
  _, together, single = seeds_runs
  for name, (ts, rows) in {"seeds": together, "envs": single}.items():
    info = json.loads((tmp_path / f"{name}.json").read_text())
    assert info["devices"] == 2
    kind = "2 seeds" if name == "seeds" else "2 envs"
    assert info["placement"] == f"{kind} over 2 of 2 devices (cpu)"
    assert info["leaf_devices"] == [2]  # split or replicated over both
    assert info["env_state_split"]
    assert info["critic_split"] == (name == "seeds")  # one seed: replicated
    with np.load(tmp_path / f"{name}.npz") as saved:
      leaves = [saved[f"arr_{i}"] for i in range(len(saved.files))]
    mine = jax.tree_util.tree_flatten_with_path(ts)[0]
    assert len(leaves) == len(mine)
    exact = 0
    for a, (path, b) in zip(leaves, mine):
      where = f"{name}: {jax.tree_util.keystr(path)}"
      if "label" in where or not np.issubdtype(np.asarray(b).dtype,
                                               np.floating):
        np.testing.assert_array_equal(a, b, err_msg=where)  # discrete
        exact += 1
      else:
        _close(a, b, where)
    assert exact >= 5
    assert len(info["rows"]) == len(rows)
    for row_two, row_one in zip(info["rows"], rows):
      for seed_two, seed_one in zip(row_two, row_one):
        assert set(seed_two) == set(seed_one)
        for key, value in seed_one.items():
          _close(seed_two[key], value, f"{name}: {key}")


def test_auto_reset_stays_a_cond_under_the_seed_vmap_and_matches_each_seed():
  # The seeded trainer's env: its reset decision is shared over the seeds,
  # so under their vmap the reset is a cond, not a select that runs the
  # reset every step (cheetah_run's reset is 200 physics steps).
  c = _config(NUM_SEEDS)
  c.algo, c.env_overrides.episode_length = "sac", 5
  trainer = train.make_trainer(c)
  env = trainer.env
  plain = envs.make(c.task, num_envs=c.num_envs, episode_length=5)
  keys = jax.random.split(jax.random.PRNGKey(0), NUM_SEEDS)
  states = [jax.jit(plain.reset)(k) for k in keys]
  # Seed 1 is 2 steps into its episodes, so the seeds end at different
  # steps: seed 0 at 5 and 10, seed 1 at 3, 8 and 13.
  states[1] = states[1].replace(info=dict(
      states[1].info, steps=states[1].info["steps"] + 2))
  stacked = jax.tree.map(lambda *x: jnp.stack(x), *states)
  actions = jax.random.uniform(jax.random.PRNGKey(1),
                               (14, NUM_SEEDS, c.num_envs, 2), minval=-1)
  seeded_step = jax.vmap(env.step, axis_name=seeds.SEED_AXIS)
  assert "cond" in conftest.primitive_names(
      jax.make_jaxpr(seeded_step)(stacked, actions[0]))
  assert "cond" not in conftest.primitive_names(jax.make_jaxpr(
      jax.vmap(plain.step))(stacked, actions[0]))  # the select it avoids
  seeded_step, alone = jax.jit(seeded_step), jax.jit(plain.step)
  dones = []
  for t in range(14):
    stacked = seeded_step(stacked, actions[t])
    states = [alone(s, actions[t, i]) for i, s in enumerate(states)]
    dones.append(np.asarray(stacked.done[:, 0]))
    for i, s in enumerate(states):
      for got, want in zip(jax.tree.leaves(stacked), jax.tree.leaves(s)):
        np.testing.assert_array_equal(np.asarray(got)[i], want)
  ends = [[t + 1 for t, d in enumerate(dones) if d[i]] for i in range(2)]
  assert ends == [[5, 10], [3, 8, 13]]

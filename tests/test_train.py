"""Tiny end-to-end runs of every algorithm on the fast probe task."""

import csv
import os

import numpy as np
import pytest

from experiments.configs import mrn, pebble, sac
from mrn_jax import train


def _probe(module, **changes):
  c = module.get_config("tiny")
  c.task = "point_probe"
  c.env_overrides.episode_length = 50
  c.num_train_steps = 1000
  c.num_seed_steps = 100
  c.unsup.num_unsup_steps = 100
  c.log_frequency = 100
  c.eval_frequency = 500
  c.num_eval_episodes = 4
  c.reward.segment_length = 10
  c.reward.max_feedback = 20
  c.reward.reward_batch = 5
  c.reward.num_interact = 100
  c.meta.num_meta_steps = 50
  c.progress_bar = False
  for k, v in changes.items():
    section = c
    *parents, leaf = k.split(".")
    for p in parents:
      section = section[p]
    section[leaf] = v
  return c


def _rows(workdir):
  with open(os.path.join(workdir, "metrics.csv")) as f:
    return list(csv.DictReader(f))


def test_sac_learns_the_probe(tmp_path):
  config = _probe(sac, num_train_steps=3000, eval_frequency=3000,
                  num_seed_steps=200)
  final = train.train(config, str(tmp_path))
  first = float(_rows(str(tmp_path))[0]["eval/episode_return"])
  # A random-init policy loses ≈ 0.5–1 per step; the learnt one homes in.
  assert final["eval/episode_return"] > first + 10, (first, final)
  assert final["eval/episode_return"] > -15


@pytest.mark.parametrize("module", [pebble, mrn], ids=["pebble", "mrn"])
def test_pbrl_run_spends_exactly_its_label_budget(tmp_path, module):
  config = _probe(module)
  final = train.train(config, str(tmp_path))
  assert final["pbrl/total_feedback"] == 20
  assert final["pbrl/labelled_pairs"] == 20
  assert final["pbrl/num_sessions"] == 4
  rows = _rows(str(tmp_path))
  spent = [float(r["pbrl/total_feedback"]) for r in rows[1:]]
  # Sessions before the chunks starting at 200..500, logged at 300..600.
  assert spent == [0, 0, 5, 10, 15, 20, 20, 20, 20, 20]
  assert all(r["pbrl/accuracy"] != "" for r in rows[3:7])
  assert rows[7]["pbrl/accuracy"] == ""  # no session once the budget is spent
  assert np.isfinite(final["eval/episode_return"])
  intrinsic = [float(r["training/intrinsic_reward"]) for r in rows[1:3]]
  assert intrinsic[0] == 0 and intrinsic[1] > 0  # seed, then the unsup phase
  if module is mrn:
    meta_steps = [float(r["meta/steps"]) for r in rows[1:]]
    # N = 50: two bilevel steps per 100-step chunk while labels remain
    # (after the first session at 200), none once the budget is spent.
    assert meta_steps[2:5] == [2, 2, 2] and meta_steps[5:] == [0] * 5
    assert float(rows[3]["meta/outer_loss"]) > 0
  else:
    assert "meta/steps" not in rows[-1]


def test_skip_teacher_never_exceeds_the_budget(tmp_path):
  config = _probe(pebble, **{"reward.teacher": "skip",
                             "reward.max_feedback": 12,
                             "num_train_steps": 800})
  final = train.train(config, str(tmp_path))
  assert final["pbrl/total_feedback"] <= 12
  assert final["pbrl/labelled_pairs"] == final["pbrl/total_feedback"]

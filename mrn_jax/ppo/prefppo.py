"""PrefPPO (B-Pref): PPO on the learned reward, the PbRL phases of
:class:`mrn_jax.ppo.trainer.PPOTrainer`.

The reward learning is :class:`mrn_jax.reward_phases.RewardPhases`, shared
with the SAC trainer (state, feedback sessions, label budget, seeds). What
PrefPPO adds, following B-Pref's ``OnPolicyRewardAlgorithm``:

* every env step goes into the episode store (raw observation, executed
  action, true reward for the teacher); queries are drawn from it;
* in the unsupervised phase (``num_seed_steps ≤ step < num_seed_steps +
  unsup.num_unsup_steps``; PPO has no seed steps, so ``num_seed_steps`` is
  0) the rollout's reward is PEBBLE's state entropy: each step's raw
  observations are added to :class:`VisitedStates`, every state the phase
  has visited (B-Pref's ``EntReplayBuffer`` holds ``unsuper_step + 100``,
  so it too keeps them all; not just the current rollout's),
  and each one's reward is its (k+1)-th nearest-neighbour distance among
  them (itself included, as stored), divided by the running std of those
  distances, updated step by step (:func:`mrn_jax.pebble.state_entropy_reward`);
  PPO takes ``ppo.unsup_num_epochs`` epochs per rollout there
  (B-Pref's ``unsuper_n_epochs``);
* after it, the reward is the ensemble mean r̂ψ(s, a)
  (:func:`mrn_jax.ppo.rollout.learned_reward`);
* the first feedback session (uniform queries) is at the end of the phase,
  then one every ``reward.num_interact`` env steps while labels remain,
  between chunks; after the first, the value network's output layer is
  re-initialised (B-Pref's ``policy.reset_value()``), nothing else: PPO
  has no buffer to relabel, its next rollout reads the new r̂.

The state-entropy rewards are computed after the rollout's env steps (no
env step reads them), in a scan over its steps in B-Pref's order: add the
step's states, measure, update the running std. The rollout's phase depends
on the step alone (the phase boundary is a multiple of ``log_frequency``,
itself whole rollouts), so under the seed vmap that ``lax.cond`` stays a
branch; in the phase the rollout's per-step r̂ is computed and discarded
(32k of B-Pref's 3–4M steps).

Differences from B-Pref: the reward model reads raw observations (B-Pref's
reads the ``VecNormalize``-d ones its policy sees, whose statistics drift);
sessions are at fixed steps between chunks (B-Pref: at the first episode end
after ``num_interaction`` steps); the budget counts labelled pairs, as the
SAC trainers do (B-Pref's ``total_feed`` counts queries asked).
"""

from __future__ import annotations

import flax
import jax
import jax.numpy as jnp

from mrn_jax import pebble
from mrn_jax.ppo.rollout import learned_reward, true_reward
from mrn_jax.reward_phases import NoRewardLearning, PbRLState, RewardPhases


@flax.struct.dataclass
class VisitedStates:
  """The raw observations of the unsupervised phase, the k-NN's reference.

  Attributes:
    obs: (capacity, obs_size); rows ≥ ``count`` are unused.
    count: () int32 states stored (a ring beyond ``capacity``).
  """

  obs: jax.Array
  count: jax.Array


def add_visited(visited: VisitedStates, obs: jax.Array) -> VisitedStates:
  """Appends ``obs`` (E, obs_size) to the ring."""
  capacity = visited.obs.shape[0]
  rows = (visited.count + jnp.arange(obs.shape[0])) % capacity
  return VisitedStates(obs=visited.obs.at[rows].set(obs),
                       count=visited.count + obs.shape[0])


class TrueReward(NoRewardLearning):
  """PPO with the env's true reward: the PPO family's no-preferences hooks
  (the rollout keeps its rewards, the config's epochs)."""

  step_reward = staticmethod(true_reward)  # reward_fn of each env step

  def rollout_rewards(self, ts, obs, rewards, step):
    del obs, step
    return rewards, ts, {}, {}

  def num_epochs(self, step) -> None:
    del step
    return None


class PrefPPOPhases(RewardPhases):
  """PrefPPO's phases over a :class:`mrn_jax.ppo.trainer.PPOTrainer`.

  Args:
    run: the run's sizes, seeds and placement.
    reset_value_head: the learner's ``reset_value_head(params, key)``, run at
      the first session.
    surf: whether sessions train the reward with SURF (the row's flag).
  """

  def __init__(self, run, *, reset_value_head, surf: bool):
    super().__init__(run, surf=surf)
    self.reset_value_head = reset_value_head
    cfg = self.config
    # Every state of the unsupervised phase fits (B-Pref keeps them all).
    self.visited_capacity = max(cfg.unsup.num_unsup_steps, cfg.num_envs)
    self.unsup_epochs = cfg.ppo.unsup_num_epochs

  step_reward = staticmethod(learned_reward)  # reward_fn of each env step

  def init(self, key) -> PbRLState:
    visited = VisitedStates(
        obs=jnp.zeros((self.visited_capacity, self.run.obs_size)),
        count=jnp.zeros((), jnp.int32))
    return super().init(key).replace(visited=visited)

  def in_unsup(self, step):
    """Whether env step ``step`` is in the unsupervised phase."""
    return (step >= self.config.num_seed_steps) & (step < self.unsup_end)

  def num_epochs(self, step):
    """PPO epochs for the rollout that starts at ``step``."""
    return jnp.where(self.in_unsup(step), self.unsup_epochs,
                     self.config.ppo.num_epochs)

  def rollout_rewards(self, ts, obs, rewards, step):
    """The rewards PPO learns from for a rollout that started at ``step``:
    in the unsupervised phase the state-entropy reward of its raw ``obs``
    (T, E, obs_size), step by step; after it ``rewards`` (T, E), the learned
    reward of :attr:`step_reward`.

    Returns:
      ``(rewards, ts, metrics, present)``: ``present`` marks
      ``training/intrinsic_reward`` as produced only in the phase.
    """
    k = self.config.unsup.knn_k

    def intrinsic(pbrl, rewards):
      del rewards

      def one(carry, step_obs):
        visited, stats = carry
        visited = add_visited(visited, step_obs)
        entropy, stats = pebble.state_entropy_reward(
            step_obs, visited.obs, visited.count, stats, k=k)
        return (visited, stats), entropy

      (visited, stats), entropy = jax.lax.scan(
          one, (pbrl.visited, pbrl.entropy_stats), obs)
      return entropy, pbrl.replace(visited=visited, entropy_stats=stats)

    unsup = self.in_unsup(step)
    rewards, pbrl = jax.lax.cond(unsup, intrinsic, lambda p, r: (r, p),
                                 ts.pbrl, rewards)
    metrics = {"training/intrinsic_reward": rewards.mean()}
    present = {"training/intrinsic_reward": unsup.astype(jnp.float32)}
    return rewards, ts.replace(pbrl=pbrl), metrics, present

  def after_session(self, ts, first, keys):
    """At the first session, a fresh value head (B-Pref ``reset_value``);
    otherwise nothing: the next rollout reads the new r̂ from ``ts.pbrl``.
    ``first`` is traced (one program for all sessions)."""
    reset_key, _ = keys
    reset = lambda t: t.replace(params=self.reset_value_head(t.params,
                                                             reset_key))
    return jax.lax.cond(first, reset, lambda t: t, ts)

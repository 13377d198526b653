"""The preference-learning phases of the SAC trainer: PEBBLE, SURF, RUNE, MRN,
RIME, QPA.

Composes the reward learning phases (:mod:`mrn_jax.reward_phases`, shared with
PrefPPO: state, sessions, label budget, seeds), PEBBLE's state entropy
(``mrn_jax.pebble``), MRN's bilevel step (``mrn_jax.meta``) and SAC for
:class:`mrn_jax.offpolicy.trainer.Trainer`. What each algorithm adds to
PEBBLE is a flag of its row of ``mrn_jax.config.ALGORITHMS``, which the
trainer passes in: SURF's sessions (60-step segments, unlabelled pairs,
pseudo-labels, cropping), RUNE's bonus on the reward the SAC update sees,
MRN's bilevel step, RIME's sessions (:mod:`mrn_jax.reward.rime`) and its
unsupervised phase (:mod:`mrn_jax.offpolicy.unsup_rewards`: its own
normalisation of the state entropy and the reward model's warm start on
it), QPA's policy-aligned queries and hybrid replay
(:mod:`mrn_jax.hybrid_replay`). :class:`TrueReward` stands in for a row
that learns no reward.
Schedule (the official scripts'):

* steps < ``num_seed_steps``: random actions; updates once more than
  ``num_seed_steps`` transitions are stored;
* then ``num_unsup_steps`` of SAC on the k-NN state-entropy reward;
* at ``num_seed_steps + num_unsup_steps``: the first feedback session
  (uniform queries), relabel the buffer, reset the critic, ``reset_update``
  catch-up updates;
* every ``num_interact`` steps while labels remain: a feedback session, then
  relabel;
* every step: SAC on the buffer's (learned) reward (RUNE: plus β_t times
  the ensemble's std of r̂ on the batch, at sampling time; the buffer keeps
  the plain r̂; QPA: after the first session while labels remain, a share
  ``qpa.recent_fraction`` of each batch from the latest
  ``qpa.num_recent_episodes`` episodes' transitions); for MRN, at every multiple of ``num_meta_steps`` after
  the first session while labels remain, the bilevel step instead (after
  that step's session, if any, on its labels): pseudo-step → outer Adam step
  of ψ → real critic/actor/α update with the new reward → relabel.

Time limits are truncation everywhere (the bootstrap uses γ·(1 − terminal)),
including inside the bilevel step, where the official code does not bootstrap
at time-limit ends.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mrn_jax import chunks, hybrid_replay, meta, replay, reward
from mrn_jax.offpolicy import unsup_rewards
from mrn_jax.reward_phases import NoRewardLearning, PbRLState, RewardPhases

__all__ = ["PbRLState", "PbRLPhases", "TrueReward", "batch_reward_metrics",
           "bilevel_sac_step"]


def batch_reward_metrics(reward_seen: jax.Array) -> dict:
  """The mean and std over a batch of the reward a SAC update saw (true,
  intrinsic or learned; the official scripts log the mean as
  ``batch_reward``)."""
  return {"training/batch_reward": reward_seen.mean(),
          "training/batch_reward_std": reward_seen.std()}


class TrueReward(NoRewardLearning):
  """SAC with the true reward: the SAC family's no-preferences hooks.

  Args:
    run: the run's sizes, seeds and placement.
    sac_updates: the trainer's ordinary SAC updates (as for
      :class:`PbRLPhases`).
  """

  def __init__(self, run, *, sac_updates):
    super().__init__(run)
    self.sac_updates = sac_updates

  def reward_for_insert(self, ts, obs, action, true_reward):
    """New transitions keep the env's reward."""
    del ts, obs, action
    return true_reward

  def update_branches(self, ts):
    """None during the seed steps, then SAC updates on the true reward."""
    seeding = ts.env_steps <= self.run.config.num_seed_steps
    branches = [lambda t, k: (t, {}),
                lambda t, k: self.sac_updates(t, k, use_true_reward=True)]
    return branches, jnp.where(seeding, 0, 1)

  def meta_block_iterations(self) -> None:
    return None


def bilevel_sac_step(sac, reward_optimizer, reward_params, reward_opt_state,
                     sac_state, batch, prefs, boot_key, update_key, *,
                     inner_lr: float, outer_weight: float):
  """MRN's bilevel step on one batch: ``meta_update`` of ψ (eq. 6–12), then
  one real SAC update on the same batch with the new reward.

  Returns:
    ``(reward_params, reward_opt_state, sac_state, metrics)``.
  """
  bootstrap = sac.bootstrap(sac_state, batch.next_obs, batch.discount,
                            boot_key)
  params, opt_state, metrics = meta.meta_update(
      reward_params, reward_opt_state, sac_state.critic_params,
      meta.MetaBatch(batch.obs, batch.action, bootstrap), prefs,
      reward_apply=reward.mean_reward, critic_apply=sac.critic_apply,
      reward_optimizer=reward_optimizer, inner_lr=inner_lr,
      outer_weight=outer_weight)
  # The real update with the new reward (ψ is not a variable of the
  # critic/actor losses, so no gradient reaches it).
  real = batch._replace(
      reward=reward.mean_reward(params, batch.obs, batch.action))
  critic_key, actor_key = jax.random.split(update_key)
  sac_state, sac_metrics = sac.critic_step(sac_state, real, critic_key)
  sac_state, sac_metrics = sac.finish_update(sac_state, real.obs, actor_key,
                                             sac_metrics)
  return params, opt_state, sac_state, {
      **sac_metrics, **metrics, **batch_reward_metrics(real.reward)}


class PbRLPhases(RewardPhases):
  """PbRL phases over a :class:`mrn_jax.offpolicy.trainer.Trainer` (SAC),
  for the config's row of ``mrn_jax.config.ALGORITHMS``: the reward SAC's updates
  see, the update branches, MRN's bilevel step, and what a feedback session
  does to SAC (:meth:`after_session`); the reward learning itself is
  :class:`mrn_jax.reward_phases.RewardPhases`.

  Args:
    run: the run's sizes, seeds and placement.
    sac: the SAC learner.
    sac_updates: the trainer's ordinary SAC updates,
      ``sac_updates(ts, key, use_true_reward, num_updates=None,
      batch_reward=None) -> (ts, metrics)``.
    updates_per_step: SAC updates per iteration of the chunk.
    surf, rune, meta, rime, qpa: the row's flags (SURF's sessions, RUNE's
      bonus, MRN's bilevel step, RIME's sessions and unsupervised phase,
      QPA's policy-aligned queries and hybrid replay).
  """

  def __init__(self, run, *, sac, sac_updates, updates_per_step: int,
               surf: bool, rune: bool, meta: bool, rime: bool = False,
               qpa: bool = False):
    super().__init__(run, surf=surf, rime=rime, qpa=qpa)
    self.qpa = qpa
    self.sac, self.sac_updates = sac, sac_updates
    self.updates_per_step = updates_per_step
    self.rune, self.is_mrn = rune, meta
    cfg = self.config
    # The unsupervised phase's reward (and, for RIME, its warm start).
    self.intrinsic = (unsup_rewards.rime_intrinsic(
        reward.make_warm_start_update(self.optimizer), k=cfg.unsup.knn_k,
        batch_size=cfg.batch_size, updates=cfg.rime.warm_start_updates)
        if rime else unsup_rewards.pebble_intrinsic(k=cfg.unsup.knn_k))

  # -- inside the scan -----------------------------------------------------
  def update_reward(self, ts, batch):
    """The reward the SAC update sees on a batch of the buffer: its stored
    (relabelled) r̂, plus for RUNE β_t · ensemble std of r̂ on the batch,
    with β_t = β_0 (1 − ρ)^t at the current env step t (RUNE's decay)."""
    if not self.rune:
      return batch.reward
    params, r = ts.pbrl.reward.params, self.config.rune
    bonus = reward.rune_beta(ts.env_steps, r.beta0, r.decay) * (
        reward.reward_std(params, batch.obs, batch.action))
    return batch.reward + bonus

  def reward_for_insert(self, ts, obs, action, true_reward):
    """The learned reward of new transitions (the buffer stays relabelled)."""
    del true_reward
    return reward.mean_reward(ts.pbrl.reward.params, obs, action)

  def update_branches(self, ts):
    """The update switch's branches and index at ``ts.env_steps``: none
    (seed steps), or SAC updates (:meth:`_sac_updates`). MRN's bilevel step
    is not among them: see :meth:`bilevel_update`."""
    step, cfg = ts.env_steps, self.config
    idle = step <= cfg.num_seed_steps
    if cfg.unsup.num_unsup_steps > 0:
      # The step of the first session has no update of its own, as in the
      # official code: its slot is the session's catch-up.
      idle |= step == self.unsup_end
    index = jnp.where(idle, 0, 1)
    unsup = step < self.unsup_end
    branches = [lambda t, k: (t, {}),
                lambda t, k: self._sac_updates(t, k, unsup)]
    return branches, index

  def meta_block_iterations(self) -> int | None:
    """MRN: iterations per block of the train chunk; a bilevel step is due
    only in a block's first iteration (its step is a multiple of
    ``num_meta_steps`` there, since chunks start at multiples of
    ``log_frequency`` and config validation makes one divide the other).
    None for PEBBLE.

    The chunk runs that first update before the block's scan, whose switch
    has no bilevel branch (:meth:`bilevel_update`):
    the bilevel step writes ψ and the relabel writes the buffer's reward
    column, and inside every iteration's ``lax.switch`` they made XLA copy
    ψ, its Adam moments and the reward column on every iteration (1.2–1.8 s
    per 1000 steps at 256×2, ``benchmarks/train_speed.py``).
    """
    if not self.is_mrn:
      return None
    cfg = self.config
    return min(cfg.meta.num_meta_steps, cfg.log_frequency) // cfg.num_envs

  def meta_due(self, ts):
    """MRN: whether this iteration's update is a bilevel step (if the seed
    still has labels, :meth:`meta_active`): as in the official scripts, the
    step is a multiple of ``num_meta_steps`` past the first session (whose
    step's slot is the catch-up), and the bilevel step runs after any
    session of its step, on its labels. It depends on the step alone, so
    under the seed vmap (``num_seeds``) it stays unbatched and its switch
    stays a switch."""
    step, n = ts.env_steps, self.config.meta.num_meta_steps
    return self.is_mrn & (step % n == 0) & (step > self.unsup_end)

  def meta_active(self, ts):
    """Whether MRN's bilevel step runs when due: labels spent, some left."""
    spent = ts.pbrl.total_feedback
    return (spent > 0) & (spent < self.config.reward.max_feedback)

  def bilevel_update(self, ts, key):
    """MRN: the update of an iteration whose bilevel step is due
    (:meth:`meta_due`; none otherwise): the bilevel step where the seed has
    labels left, else SAC updates; then the relabel with the new ψ.

    Returns ``(ts, metrics, present, updated)``, as the train chunk's
    per-iteration switch does. The relabel runs after the switch: a branch
    that writes the buffer makes XLA copy its reward column.
    """
    due = self.meta_due(ts)
    sac_or_bilevel = lambda t, k: chunks.switch_with_metrics(
        self.meta_active(t).astype(jnp.int32),
        [lambda t, k: self.sac_updates(t, k, False),
         self._meta_update], t, k)
    ts, metrics, present = chunks.switch_with_metrics(
        due.astype(jnp.int32), [lambda t, k: (t, {}), sac_or_bilevel], ts,
        key)
    ts = ts.replace(buffer=replay.relabel(
        ts.buffer, self.reward_fn(ts.pbrl.reward.params),
        active=due & self.meta_active(ts)))
    return ts, metrics, present, due.astype(jnp.float32)

  def _sac_updates(self, ts, key, unsup):
    """The trainer's ``updates_per_step`` SAC updates on the buffer's learned
    reward, or in the unsupervised phase (``unsup``, traced) on PEBBLE's
    normalised k-NN state-entropy reward.

    One branch for both phases, with a ``lax.cond`` around the reward
    alone: two switch branches that each ran a SAC update compiled it
    twice, and made XLA copy SAC's parameters and Adam moments on every
    iteration (0.6 s per 1000 steps at 256×2).
    """
    def intrinsic(batch, stats, learner, k):
      return self.intrinsic(ts.buffer, batch, stats, learner, k)

    def learned(batch, stats, learner, k):
      shapes = jax.eval_shape(intrinsic, batch, stats, learner, k)[3]
      none = jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), shapes)
      return self.update_reward(ts, batch), stats, learner, none

    def one(carry, k):
      sac_state, stats, learner = carry
      sample_key, update_key = jax.random.split(k)
      batch = self._sample(ts, sample_key, unsup)
      rewards, stats, learner, unsup_metrics = jax.lax.cond(
          unsup, intrinsic, learned, batch, stats, learner,
          jax.random.fold_in(k, 1))
      sac_state, metrics = self.sac.update(
          sac_state, batch._replace(reward=rewards), update_key)
      return (sac_state, stats, learner), {
          **metrics, **unsup_metrics, **batch_reward_metrics(rewards),
          "training/intrinsic_reward": rewards.mean()}

    # RIME's warm start writes the reward learner; the others leave it out.
    learner = ts.pbrl.reward if self.rime else None
    keys = jax.random.split(key, self.updates_per_step)
    (sac_state, stats, learner), metrics = jax.lax.scan(
        one, (ts.sac, ts.pbrl.entropy_stats, learner), keys)
    pbrl = ts.pbrl.replace(entropy_stats=stats)
    if self.rime:
      pbrl = pbrl.replace(reward=learner)
    ts = ts.replace(sac=sac_state, pbrl=pbrl)
    present = {k: unsup.astype(jnp.float32) for k in metrics
               if k == "training/intrinsic_reward" or k.startswith("rime/")}
    return ts, jax.tree.map(jnp.mean, metrics), present

  def _sample(self, ts, key, unsup):
    """A SAC batch: uniform, or for QPA after the first session while the
    seed has labels left (and not in the unsupervised phase, ``unsup``) a
    hybrid one (:mod:`mrn_jax.hybrid_replay`) whose recent window is the
    latest ``qpa.num_recent_episodes`` × episode length transitions."""
    cfg = self.config
    if not self.qpa:
      return replay.sample(ts.buffer, key, cfg.batch_size, cfg.sac.discount)
    spent = ts.pbrl.total_feedback
    active = ~unsup & (spent < cfg.reward.max_feedback)
    return hybrid_replay.sample(
        ts.buffer, key, cfg.batch_size, cfg.sac.discount,
        recent_fraction=cfg.qpa.recent_fraction,
        window=cfg.qpa.num_recent_episodes * self.run.episode_length,
        active=active)

  def _meta_update(self, ts, key):
    """MRN's bilevel step in place of the first of this iteration's
    ``updates_per_step`` updates; the others are ordinary SAC updates on the
    new reward (computed on their batches: the buffer is relabelled after
    the switch, :meth:`bilevel_update`)."""
    bilevel_key, rest_key = jax.random.split(key)
    ts, metrics = self._bilevel_step(ts, bilevel_key)
    n = self.updates_per_step
    if n == 1:
      return ts, metrics
    learned = self.reward_fn(ts.pbrl.reward.params)
    ts, rest = self.sac_updates(
        ts, rest_key, False, num_updates=n - 1,
        batch_reward=lambda batch: learned(batch.obs, batch.action))
    mean = {k: (metrics[k] + (n - 1) * v) / n for k, v in rest.items()}
    return ts, {**metrics, **mean}

  def _bilevel_step(self, ts, key):
    """MRN's bilevel step on a replay batch and the last labelled pairs."""
    cfg = self.config
    sample_key, boot_key, shuffle_key, update_key = jax.random.split(key, 4)
    batch = replay.sample(ts.buffer, sample_key, cfg.batch_size,
                          cfg.sac.discount)
    recent = reward.recent_first_steps(ts.pbrl.prefs, cfg.reward.reward_batch,
                                       shuffle_key, offset=self.window)
    prefs = meta.PreferenceBatch(recent.obs0, recent.action0, recent.obs1,
                                 recent.action1, recent.label, recent.weight)
    learner = ts.pbrl.reward
    with jax.named_scope("bilevel_step"):  # tests/test_train_invariants.py
      params, opt_state, sac_state, metrics = bilevel_sac_step(
          self.sac, self.optimizer, learner.params, learner.opt_state,
          ts.sac, batch, prefs, boot_key, update_key,
          inner_lr=cfg.sac.critic_lr, outer_weight=cfg.meta.outer_weight)
    pbrl = ts.pbrl.replace(reward=learner.replace(params=params,
                                                  opt_state=opt_state))
    ts = ts.replace(sac=sac_state, pbrl=pbrl)  # relabel: bilevel_update
    return ts, metrics

  # -- between chunks (Python-driven) --------------------------------------
  def after_session(self, ts, first, keys):
    """After a session: relabel the buffer with the new r̂; at the first,
    reset the critic (fresh parameters and optimizer) and run
    ``reset_update`` catch-up SAC updates (PEBBLE's critic reset).

    ``first`` is traced, so the first and later sessions share one program.
    """
    cfg = self.config
    reset_key, update_key = keys
    ts = ts.replace(buffer=replay.relabel(
        ts.buffer, self.reward_fn(ts.pbrl.reward.params)))

    def reset_and_catch_up(ts):
      ts = ts.replace(sac=self.sac.reset_critic(ts.sac, reset_key))
      if cfg.unsup.reset_update > 0:
        ts, _ = self.sac_updates(
            ts, update_key, False, num_updates=cfg.unsup.reset_update,
            batch_reward=lambda batch: self.update_reward(ts, batch))
      return ts

    return jax.lax.cond(first, reset_and_catch_up, lambda t: t, ts)

  def check_feedback(self, ts) -> None:
    """MRN: ``meta_update`` trusts its labels; check every seed's."""
    if not self.is_mrn:
      return
    num_seeds = self.run.num_seeds
    counts = jax.device_get(ts.pbrl.prefs.count).reshape(num_seeds)
    labels = jax.device_get(ts.pbrl.prefs.label).reshape(num_seeds, -1)
    for count, seed_labels in zip(counts, labels):
      meta.check_labels(seed_labels[:int(count)])

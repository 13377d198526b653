"""The preference-learning phases of the trainer: PEBBLE, SURF, RUNE, MRN.

Composes the reward learner (``mrn_jax.reward``), PEBBLE's state entropy
(``mrn_jax.pebble``), MRN's bilevel step (``mrn_jax.meta``) and SAC for
:class:`mrn_jax.train.Trainer`. What each algorithm adds to PEBBLE is its
row of ``mrn_jax.config.ALGORITHMS``: SURF's sessions (60-step segments,
unlabelled pairs, pseudo-labels, cropping), RUNE's bonus on the reward the
SAC update sees, MRN's bilevel step. Schedule (REFERENCE.md §1):

* steps < ``num_seed_steps``: random actions, no updates;
* then ``num_unsup_steps`` of SAC on the k-NN state-entropy reward;
* at ``num_seed_steps + num_unsup_steps``: the first feedback session
  (uniform queries), relabel the buffer, reset the critic, ``reset_update``
  catch-up updates;
* every ``num_interact`` steps while labels remain: a feedback session, then
  relabel;
* every step: SAC on the buffer's (learned) reward (RUNE: plus β_t times
  the ensemble's std of r̂ on the batch, at sampling time; the buffer keeps
  the plain r̂); for MRN, every
  ``num_meta_steps`` steps while labels remain, the bilevel step instead:
  pseudo-step → outer Adam step of ψ → real critic/actor/α update with the new
  reward → relabel.

Time limits are truncation everywhere (the bootstrap uses γ·(1 − terminal)),
including inside the bilevel step, where the official code does not bootstrap
at time-limit ends.
"""

from __future__ import annotations

import flax
import jax
import jax.numpy as jnp

from typing import Any

from mrn_jax import config as config_lib, meta, pebble, replay, reward
from mrn_jax import seeds as seeds_lib, train as train_lib


@flax.struct.dataclass
class PbRLState:
  """The preference learner's part of the train state.

  Attributes:
    reward: the reward ensemble and its Adam state.
    prefs: the preference dataset.
    episodes: the last episodes, queries are drawn from them.
    entropy_stats: running std of the k-NN distance (PEBBLE).
    total_feedback: labels spent so far.
    num_sessions: feedback sessions so far.
    accuracy: the reward model's training accuracy after the last session.
    unlabelled: SURF's unlabelled pairs (a dataset whose labels are unused);
      None without SURF.
  """

  reward: reward.RewardLearnerState
  prefs: reward.PreferenceDataset
  episodes: reward.EpisodeStore
  entropy_stats: pebble.RunningMeanStd
  total_feedback: jax.Array
  num_sessions: jax.Array
  accuracy: jax.Array
  unlabelled: Any = None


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
  return params, opt_state, sac_state, {**sac_metrics, **metrics}


class PbRLPhases:
  """PbRL phases over a :class:`mrn_jax.train.Trainer`, for the config's
  row of ``mrn_jax.config.ALGORITHMS``."""

  def __init__(self, trainer):
    self.trainer = trainer
    self.config = config = trainer.config
    r = config.reward
    self.algorithm = config_lib.algorithm(config)
    self.optimizer = reward.make_reward_optimizer(r.lr)
    self.teacher = reward.make_teacher(r.teacher)
    # Extra steps stored on each side of a segment (SURF's window).
    self.window = config.surf.window if self.algorithm.surf else 0
    if self.algorithm.surf:
      s = config.surf
      self.session = reward.make_surf_feedback_session(
          self.teacher, reward.make_surf_trainer(
              self.optimizer, batch_size=r.batch_size, mu=s.mu,
              threshold_u=s.threshold_u, lambda_u=s.lambda_u,
              window=s.window, crop_range=s.crop_range),
          feed_type=r.feed_type, num_queries=r.reward_batch,
          inv_label_ratio=s.inv_label_ratio, reward_update=s.reward_update,
          segment_length=r.segment_length, window=s.window,
          large_batch=r.large_batch, batch_size=r.batch_size)
    else:
      self.session = reward.make_feedback_session(
          self.teacher, reward.make_reward_trainer(
              self.optimizer, max_epochs=r.reward_update,
              batch_size=r.batch_size),
          feed_type=r.feed_type, num_queries=r.reward_batch,
          segment_length=r.segment_length, large_batch=r.large_batch)
    self.unsup_end = config.num_seed_steps + config.unsup.num_unsup_steps
    feedback = self._feedback
    if trainer.num_seeds > 1:
      feedback = seeds_lib.over_seeds(self._seed_feedback, (0, None, 0))
    self.feedback = jax.jit(trainer.placement.wrap(feedback),
                            donate_argnums=0)

  @property
  def is_mrn(self) -> bool:
    return self.algorithm.meta

  def unlabelled_capacity(self) -> int:
    """SURF's unlabelled ring: ``surf.unlabelled_capacity``, or ten
    sessions' worth (at most the whole budget's)."""
    cfg = self.config
    r, s = cfg.reward, cfg.surf
    sessions = min(10, -(-r.max_feedback // r.reward_batch))
    return s.unlabelled_capacity or sessions * r.reward_batch * s.inv_label_ratio

  def init(self, key) -> PbRLState:
    t, r = self.trainer, self.config.reward
    stored = r.segment_length + 2 * self.window
    unlabelled = None
    if self.algorithm.surf:
      unlabelled = reward.init_preferences(self.unlabelled_capacity(), stored,
                                           t.obs_size, t.action_size)
    return PbRLState(
        reward=reward.init_reward_learner(
            key, t.obs_size, t.action_size, n_members=r.ensemble_size,
            hidden_size=r.hidden_dim, depth=r.hidden_depth,
            optimizer=self.optimizer),
        prefs=reward.init_preferences(
            r.dataset_capacity or r.max_feedback, stored, t.obs_size,
            t.action_size),
        episodes=reward.init_episode_store(
            self.config.num_envs, t.episode_length, t.obs_size, t.action_size,
            max_episodes=r.num_episodes),
        entropy_stats=pebble.init_running_stats(),
        total_feedback=jnp.zeros((), jnp.int32),
        num_sessions=jnp.zeros((), jnp.int32),
        accuracy=jnp.zeros(()),
        unlabelled=unlabelled)

  # -- inside the scan -----------------------------------------------------
  def reward_fn(self, params):
    return lambda obs, action: reward.mean_reward(params, obs, action)

  def update_reward(self, ts, batch):
    """The reward the SAC update sees on a batch of the buffer: its stored
    (relabelled) r̂, plus for RUNE β_t · ensemble std of r̂ on the batch,
    with β_t = β_0 (1 − ρ)^t at the current env step t (REFERENCE §1)."""
    if not self.algorithm.rune:
      return batch.reward
    params, r = ts.pbrl.reward.params, self.config.rune
    bonus = reward.rune_beta(ts.env_steps, r.beta0, r.decay) * (
        reward.reward_std(params, batch.obs, batch.action))
    return batch.reward + bonus

  def reward_for_insert(self, ts, obs, action):
    """The learned reward of new transitions (the buffer stays relabelled)."""
    return reward.mean_reward(ts.pbrl.reward.params, obs, action)

  def record_step(self, pbrl: PbRLState, obs, action, true_reward, done):
    del done  # fixed-length episodes: the store counts steps itself
    return pbrl.replace(episodes=reward.add_step(pbrl.episodes, obs, action,
                                                 true_reward))

  def update_branches(self, ts):
    """The update switch's branches and index at ``ts.env_steps``: none
    (seed steps), or SAC updates (:meth:`_sac_updates`). MRN's bilevel step
    is not among them: see :meth:`bilevel_update`."""
    step = ts.env_steps
    index = jnp.where(step < self.config.num_seed_steps, 0, 1)
    unsup = step < self.unsup_end
    branches = [lambda t, k: (t, {}),
                lambda t, k: self._sac_updates(t, k, unsup)]
    return branches, index

  def meta_block_iterations(self) -> int | None:
    """MRN: iterations per block of the train chunk; a bilevel step is due
    only in a block's last iteration (a step count crosses a multiple of
    ``num_meta_steps`` there, since chunks start at multiples of
    ``log_frequency`` and config validation makes one divide the other).
    None for PEBBLE.

    The chunk runs a block's iterations in a scan whose switch has no
    bilevel branch, and that last update after it (:meth:`bilevel_update`):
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
    still has labels, :meth:`meta_active`): the SAC phase, and the step
    crosses a multiple of ``num_meta_steps``. It depends on the step alone,
    so under the seed vmap (``num_seeds``) it stays unbatched and its switch
    stays a switch."""
    cfg = self.config
    step, n = ts.env_steps, cfg.meta.num_meta_steps
    crosses = (step // n) != ((step + cfg.num_envs) // n)
    return self.is_mrn & crosses & (step >= self.unsup_end)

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
    sac_or_bilevel = lambda t, k: train_lib.switch_with_metrics(
        self.meta_active(t).astype(jnp.int32),
        [lambda t, k: self.trainer.sac_updates(t, k, False),
         self._meta_update], t, k)
    ts, metrics, present = train_lib.switch_with_metrics(
        due.astype(jnp.int32), [lambda t, k: (t, {}), sac_or_bilevel], ts,
        key)
    ts = ts.replace(buffer=replay.relabel(
        ts.buffer, self.reward_fn(ts.pbrl.reward.params),
        active=due & self.meta_active(ts)))
    return ts, metrics, present, due.astype(jnp.float32)

  def _sac_updates(self, ts, key, unsup):
    """``updates_per_step`` SAC updates on the buffer's learned reward, or
    in the unsupervised phase (``unsup``, traced) on PEBBLE's normalised
    k-NN state-entropy reward.

    One branch for both phases, with a ``lax.cond`` around the reward
    alone: two switch branches that each ran a SAC update compiled it
    twice, and made XLA copy SAC's parameters and Adam moments on every
    iteration (0.6 s per 1000 steps at 256×2).
    """
    cfg = self.config

    def intrinsic(batch, stats):
      return pebble.state_entropy_reward(batch.obs, ts.buffer.obs,
                                         ts.buffer.size, stats,
                                         k=cfg.unsup.knn_k)

    def one(carry, k):
      sac_state, stats = carry
      sample_key, update_key = jax.random.split(k)
      batch = replay.sample(ts.buffer, sample_key, cfg.batch_size,
                            cfg.sac.discount)
      rewards, stats = jax.lax.cond(
          unsup, intrinsic, lambda b, s: (self.update_reward(ts, b), s),
          batch, stats)
      sac_state, metrics = self.trainer.sac.update(
          sac_state, batch._replace(reward=rewards), update_key)
      return (sac_state, stats), {**metrics,
                                  "training/intrinsic_reward": rewards.mean()}

    keys = jax.random.split(key, cfg.updates_per_step)
    (sac_state, stats), metrics = jax.lax.scan(
        one, (ts.sac, ts.pbrl.entropy_stats), keys)
    ts = ts.replace(sac=sac_state,
                    pbrl=ts.pbrl.replace(entropy_stats=stats))
    present = {"training/intrinsic_reward": unsup.astype(jnp.float32)}
    return ts, jax.tree.map(jnp.mean, metrics), present

  def _meta_update(self, ts, key):
    """MRN's bilevel step in place of the first of this iteration's
    ``updates_per_step`` updates; the others are ordinary SAC updates on the
    new reward (computed on their batches: the buffer is relabelled after
    the switch, :meth:`bilevel_update`)."""
    bilevel_key, rest_key = jax.random.split(key)
    ts, metrics = self._bilevel_step(ts, bilevel_key)
    n = self.config.updates_per_step
    if n == 1:
      return ts, metrics
    learned = self.reward_fn(ts.pbrl.reward.params)
    ts, rest = self.trainer.sac_updates(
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
          self.trainer.sac, self.optimizer, learner.params, learner.opt_state,
          ts.sac, batch, prefs, boot_key, update_key,
          inner_lr=cfg.sac.critic_lr, outer_weight=cfg.meta.outer_weight)
    pbrl = ts.pbrl.replace(reward=learner.replace(params=params,
                                                  opt_state=opt_state))
    ts = ts.replace(sac=sac_state, pbrl=pbrl)  # relabel: bilevel_update
    return ts, metrics

  def chunk_metrics(self, ts) -> dict:
    return {"pbrl/total_feedback": ts.pbrl.total_feedback.astype(jnp.float32),
            "pbrl/labelled_pairs": ts.pbrl.prefs.count.astype(jnp.float32),
            "pbrl/reward_accuracy": ts.pbrl.accuracy,
            "pbrl/num_sessions": ts.pbrl.num_sessions.astype(jnp.float32)}

  # -- between chunks (Python-driven) --------------------------------------
  def _feedback(self, ts, key, first):
    """One feedback session, relabel; at the first, critic reset + catch-up.

    ``first`` is traced, so the first and later sessions share one program.
    """
    cfg = self.config
    session_key, reset_key, update_key = jax.random.split(key, 3)
    pbrl = ts.pbrl
    budget_left = cfg.reward.max_feedback - pbrl.total_feedback
    if self.algorithm.surf:
      learner, prefs, unlabelled, metrics = self.session(
          pbrl.reward, pbrl.prefs, pbrl.unlabelled, pbrl.episodes,
          session_key, first, budget_left)
      pbrl = pbrl.replace(unlabelled=unlabelled)
    else:
      learner, prefs, metrics = self.session(pbrl.reward, pbrl.prefs,
                                             pbrl.episodes, session_key,
                                             first, budget_left)
    labelled = metrics["reward/labelled"].astype(jnp.int32)
    pbrl = pbrl.replace(reward=learner, prefs=prefs,
                        total_feedback=pbrl.total_feedback + labelled,
                        num_sessions=pbrl.num_sessions + 1,
                        accuracy=metrics["reward/accuracy"])
    ts = ts.replace(pbrl=pbrl,
                    buffer=replay.relabel(ts.buffer,
                                          self.reward_fn(learner.params)))

    def reset_and_catch_up(ts):
      ts = ts.replace(sac=self.trainer.sac.reset_critic(ts.sac, reset_key))
      if cfg.unsup.reset_update > 0:
        ts, _ = self.trainer.sac_updates(
            ts, update_key, False, num_updates=cfg.unsup.reset_update,
            batch_reward=lambda batch: self.update_reward(ts, batch))
      return ts

    ts = jax.lax.cond(first, reset_and_catch_up, lambda t: t, ts)
    metrics = {f"pbrl/{k.split('/', 1)[1]}": v for k, v in metrics.items()
               if jnp.ndim(v) == 0}
    return ts, metrics

  def _seed_feedback(self, ts, key, first, active):
    """One seed's session under the seed vmap; a seed whose labels are
    spent (``active`` false) keeps its state, as a run of its own would."""
    shapes = jax.eval_shape(self._feedback, ts, key, first)[1]
    idle = {k: jnp.zeros(v.shape, v.dtype) for k, v in shapes.items()}
    return jax.lax.cond(active, lambda t: self._feedback(t, key, first),
                        lambda t: (t, idle), ts)

  def labels_left(self, ts):
    """Host booleans, one per seed: whether the seed has labels left."""
    spent = jax.device_get(ts.pbrl.total_feedback)
    spent = spent.reshape(self.trainer.num_seeds)
    return spent < self.config.reward.max_feedback

  def feedback_args(self, ts, step: int):
    """The arguments of :attr:`feedback` for a session at ``step``, each
    seed's key a function of (its seed, step); seeded runs also pass which
    seeds still have labels."""
    first = jnp.asarray(step == self.unsup_end)
    keys = [jax.random.fold_in(jax.random.PRNGKey(s), step)
            for s in self.trainer.seeds]
    if self.trainer.num_seeds == 1:
      return ts, keys[0], first
    return ts, jnp.stack(keys), first, jnp.asarray(self.labels_left(ts))

  def before_chunk(self, ts, step: int):
    """Runs a feedback session when one is due at ``step``; returns the new
    state and one dict of session metrics per seed (empty where none ran)."""
    cfg = self.config
    num_seeds = self.trainer.num_seeds
    none = [{} for _ in range(num_seeds)]
    if step < self.unsup_end:
      return ts, none
    due = (step - self.unsup_end) % cfg.reward.num_interact == 0
    active = self.labels_left(ts)
    if not due or not active.any():
      return ts, none
    ts, metrics = self.feedback(*self.feedback_args(ts, step))
    if self.algorithm.meta:  # meta_update trusts its labels; check them
      counts = jax.device_get(ts.pbrl.prefs.count).reshape(num_seeds)
      labels = jax.device_get(ts.pbrl.prefs.label).reshape(num_seeds, -1)
      for count, seed_labels in zip(counts, labels):
        meta.check_labels(seed_labels[:int(count)])
    per_seed = train_lib.host_metrics(metrics, num_seeds)
    return ts, [m if ran else {} for m, ran in zip(per_seed, active)]


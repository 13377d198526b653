"""Reward learning from preferences, for any RL learner (SAC or PPO).

The learner-agnostic half of the PbRL trainers: the preference learner's
state (:class:`PbRLState`), recording episodes for queries, the feedback
session with its label budget, counters and accuracy, one session per seed
under the seed vmap, and the schedule of sessions (the official code's: the
first, uniform, session at ``num_seed_steps + num_unsup_steps``, then one
every ``num_interact`` env steps while labels remain), run between chunks.

What a session means for the RL learner is :meth:`RewardPhases.after_session`,
the one hook a learner fills in: SAC relabels its replay buffer and, at the
first session, resets its critic and runs ``reset_update`` catch-up updates
(:mod:`mrn_jax.offpolicy.reward_hooks`); PPO resets its value head at the first
session (:mod:`mrn_jax.ppo.prefppo`).

A family's trainer builds it from the run's :class:`mrn_jax.run_setup.RunShape`
and the row's flags; its state has a ``pbrl`` field.
"""

from __future__ import annotations

from typing import Any

import flax
import jax
import jax.numpy as jnp
import optax

from mrn_jax import config as config_lib, pebble, reward
from mrn_jax import chunks, seeds as seeds_lib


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
    visited: the states PEBBLE's k-NN entropy is measured against, for a
      learner without a replay buffer (PrefPPO,
      :class:`mrn_jax.ppo.prefppo.VisitedStates`); None for SAC, whose
      replay buffer holds them.
  """

  reward: reward.RewardLearnerState
  prefs: reward.PreferenceDataset
  episodes: reward.EpisodeStore
  entropy_stats: pebble.RunningMeanStd
  total_feedback: jax.Array
  num_sessions: jax.Array
  accuracy: jax.Array
  unlabelled: Any = None
  visited: Any = None


class NoRewardLearning:
  """The rows that learn from the true reward: no preferences, no sessions.

  A null object with the reward phases' interface, so the host loop and the
  chunks treat every row alike: no state (``None``), no metrics, no session
  ever due. A family's own null (e.g. ``offpolicy.reward_hooks.TrueReward``)
  adds what its chunk asks of the phases.

  Args:
    run: the run's sizes, seeds and placement.
  """

  learns = False  # whether a feedback program is compiled and run
  waits_for_human = False

  def __init__(self, run):
    self.run = run

  def init(self, key):
    del key
    return None

  def record_step(self, pbrl, *step):
    del step
    return pbrl

  def chunk_metrics(self, ts) -> dict:
    del ts
    return {}

  def health_metrics(self, ts) -> dict:
    del ts
    return {}

  def session_due(self, step: int) -> bool:
    del step
    return False

  def before_chunk(self, ts, step: int):
    del step
    return ts, [{} for _ in range(self.run.num_seeds)]

  def open(self, workdir: str, should_stop=lambda: False,
           before_session=lambda: None) -> None:
    del workdir, should_stop, before_session

  def close(self) -> None:
    pass


class RewardPhases:
  """Reward learning for any RL learner; subclasses say what a session does
  to it (:meth:`after_session`).

  Args:
    run: the run's sizes, seeds and placement.
    surf: whether sessions train the reward with SURF (the row's flag).
    rime: whether sessions train it with RIME's trust filter and label
      flips (the row's flag; its state is ``PbRLState.reward.rime``).
    qpa: whether queries come from the latest ``qpa.num_recent_episodes``
      episodes only (QPA's policy-aligned queries, the row's flag).
  """

  learns = True

  def __init__(self, run, *, surf: bool, rime: bool = False,
               qpa: bool = False):
    self.run = run
    self.config = config = run.config
    r = config.reward
    self.surf, self.rime = surf, rime
    self.optimizer = reward.make_reward_optimizer(r.lr)
    # A person labels in a browser (mrn_jax.human), or a scripted teacher.
    self.waits_for_human = r.teacher == config_lib.HUMAN_TEACHER
    self.human = None  # the HumanTeacher, from open() (a person only)
    self.should_stop = lambda: False
    self.before_session = lambda: None
    self.teacher = None if self.waits_for_human else reward.make_teacher(
        r.teacher, r.teacher_eps_mistake)
    # Extra steps stored on each side of a segment (SURF's window).
    self.window = config.surf.window if surf else 0
    # QPA: the episodes queries may come from (None: the whole store).
    num_recent = config.qpa.num_recent_episodes if qpa else None
    if surf:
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
    elif self.waits_for_human:
      select, self.human_update = reward.make_human_session(
          self._reward_trainer(), feed_type=r.feed_type,
          num_queries=r.reward_batch, segment_length=r.segment_length,
          large_batch=r.large_batch, num_recent=num_recent)
      self.human_select = jax.jit(select)
      self.human_feedback = jax.jit(run.placement.wrap(
          self._human_feedback), donate_argnums=0)
    else:
      self.session = reward.make_feedback_session(
          self.teacher, self._reward_trainer(), feed_type=r.feed_type,
          num_queries=r.reward_batch, segment_length=r.segment_length,
          large_batch=r.large_batch, num_recent=num_recent)
    self.unsup_end = config.num_seed_steps + config.unsup.num_unsup_steps
    feedback = self._feedback
    if run.num_seeds > 1:
      feedback = seeds_lib.over_seeds(self._seed_feedback, (0, None, 0))
    self.feedback = jax.jit(run.placement.wrap(feedback),
                            donate_argnums=0)

  def _render_size(self) -> int:
    """Floats per step the episode store keeps for rendering (a person
    labels), else 0."""
    if not self.waits_for_human:
      return 0
    from mrn_jax import envs
    from mrn_jax.human import teacher
    return teacher.render_size(envs.make(self.config.task))

  def _reward_trainer(self):
    r = self.config.reward
    if self.rime:
      m = self.config.rime
      return reward.make_rime_trainer(
          self.optimizer, max_epochs=r.reward_update, batch_size=r.batch_size,
          min_epochs=m.least_reward_update, stop_accuracy=m.stop_accuracy,
          alpha=m.threshold_alpha, beta_init=m.threshold_beta_init,
          beta_min=m.threshold_beta_min,
          beta_decay_epochs=m.beta_decay_epochs,
          flipping_tau=m.flipping_tau,
          warmup_epochs=config_lib.rime_warmup_epochs(self.config))
    return reward.make_reward_trainer(self.optimizer,
                                      max_epochs=r.reward_update,
                                      batch_size=r.batch_size)

  def unlabelled_capacity(self) -> int:
    """SURF's unlabelled ring: ``surf.unlabelled_capacity``, or ten
    sessions' worth (at most the whole budget's)."""
    cfg = self.config
    r, s = cfg.reward, cfg.surf
    sessions = min(10, -(-r.max_feedback // r.reward_batch))
    return s.unlabelled_capacity or sessions * r.reward_batch * s.inv_label_ratio

  def init(self, key) -> PbRLState:
    t, r = self.run, self.config.reward
    stored = r.segment_length + 2 * self.window
    unlabelled = None
    if self.surf:
      unlabelled = reward.init_preferences(self.unlabelled_capacity(), stored,
                                           t.obs_size, t.action_size)
    learner = reward.init_reward_learner(
        key, t.obs_size, t.action_size, n_members=r.ensemble_size,
        hidden_size=r.hidden_dim, depth=r.hidden_depth,
        optimizer=self.optimizer)
    if self.rime:
      learner = learner.replace(rime=reward.init_rime_state())
    return PbRLState(
        reward=learner,
        prefs=reward.init_preferences(
            r.dataset_capacity or r.max_feedback, stored, t.obs_size,
            t.action_size),
        episodes=reward.init_episode_store(
            self.config.num_envs, t.episode_length, t.obs_size, t.action_size,
            max_episodes=r.num_episodes,
            # a person sees rendered segments: keep what rendering needs
            render_size=self._render_size()),
        entropy_stats=pebble.init_running_stats(),
        total_feedback=jnp.zeros((), jnp.int32),
        num_sessions=jnp.zeros((), jnp.int32),
        accuracy=jnp.zeros(()),
        unlabelled=unlabelled)

  # -- inside the scan -----------------------------------------------------
  def reward_fn(self, params):
    return lambda obs, action: reward.mean_reward(params, obs, action)

  def record_step(self, pbrl: PbRLState, obs, action, true_reward, done,
                  env_state=None):
    """Records one env step into the episode store (the teacher reads the
    true reward; queries are drawn from the last ``num_episodes``), with
    what rendering ``env_state`` needs (the state ``obs`` came from)
    when a person labels."""
    del done  # fixed-length episodes: the store counts steps itself
    render = None
    if pbrl.episodes.render_state is not None:
      from mrn_jax.human import teacher
      render = teacher.render_state(env_state)
    return pbrl.replace(episodes=reward.add_step(pbrl.episodes, obs, action,
                                                 true_reward, render))

  def chunk_metrics(self, ts) -> dict:
    return {"pbrl/total_feedback": ts.pbrl.total_feedback.astype(jnp.float32),
            "pbrl/labelled_pairs": ts.pbrl.prefs.count.astype(jnp.float32),
            "pbrl/reward_accuracy": ts.pbrl.accuracy,
            "pbrl/num_sessions": ts.pbrl.num_sessions.astype(jnp.float32)}

  def health_metrics(self, ts) -> dict:
    """The reward model's parameter norm, for the host's NaN/Inf guard."""
    return {"health/reward_param_norm": optax.tree.norm(ts.pbrl.reward.params)}

  # -- between chunks (Python-driven) --------------------------------------
  def after_session(self, ts, first, keys):
    """What a session does to the RL learner, after ψ changed: a pure
    function of the state with the new ``ts.pbrl``. ``first`` (traced) is
    whether it was the run's first session; ``keys`` two PRNG keys for it.
    The default: nothing (the learner reads r̂ from ``ts.pbrl``)."""
    del first, keys
    return ts

  def check_feedback(self, ts) -> None:
    """Host-side checks of a session's outcome (none by default)."""
    del ts

  def _feedback(self, ts, key, first):
    """One feedback session, then :meth:`after_session`.

    ``first`` is traced, so the first and later sessions share one program.
    """
    cfg = self.config
    session_key, *learner_keys = jax.random.split(key, 3)
    pbrl = ts.pbrl
    budget_left = cfg.reward.max_feedback - pbrl.total_feedback
    if self.surf:
      learner, prefs, unlabelled, metrics = self.session(
          pbrl.reward, pbrl.prefs, pbrl.unlabelled, pbrl.episodes,
          session_key, first, budget_left)
      pbrl = pbrl.replace(unlabelled=unlabelled)
    else:
      learner, prefs, metrics = self.session(pbrl.reward, pbrl.prefs,
                                             pbrl.episodes, session_key,
                                             first, budget_left)
    return self._record_session(ts.replace(pbrl=pbrl), learner, prefs,
                                metrics, first, learner_keys)

  def _human_feedback(self, ts, key, first, pairs, label, valid):
    """:meth:`_feedback` with a person's labels of the selected ``pairs``
    (the same keys, so only the labels differ from a scripted session)."""
    session_key, *learner_keys = jax.random.split(key, 3)
    pbrl = ts.pbrl
    learner, prefs, metrics = self.human_update(
        pbrl.reward, pbrl.prefs, pairs, label, valid, session_key)
    return self._record_session(ts, learner, prefs, metrics, first,
                                learner_keys)

  def _record_session(self, ts, learner, prefs, metrics, first, learner_keys):
    """Counts a session's labels into the state, then
    :meth:`after_session`; returns ``(ts, scalar metrics)``."""
    pbrl = ts.pbrl
    labelled = metrics["reward/labelled"].astype(jnp.int32)
    pbrl = pbrl.replace(reward=learner, prefs=prefs,
                        total_feedback=pbrl.total_feedback + labelled,
                        num_sessions=pbrl.num_sessions + 1,
                        accuracy=metrics["reward/accuracy"])
    ts = self.after_session(ts.replace(pbrl=pbrl), first, learner_keys)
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
    spent = spent.reshape(self.run.num_seeds)
    return spent < self.config.reward.max_feedback

  def feedback_args(self, ts, step: int):
    """The arguments of :attr:`feedback` for a session at ``step``, each
    seed's key a function of (its seed, step); seeded runs also pass which
    seeds still have labels."""
    first = jnp.asarray(step == self.unsup_end)
    keys = [jax.random.fold_in(jax.random.PRNGKey(s), step)
            for s in self.run.seeds]
    if self.run.num_seeds == 1:
      return ts, keys[0], first
    return ts, jnp.stack(keys), first, jnp.asarray(self.labels_left(ts))

  def session_due(self, step: int) -> bool:
    """Whether the schedule has a session at ``step`` (the first at the end
    of the unsupervised phase, then every ``num_interact`` steps), labels
    left or not."""
    if step < self.unsup_end:
      return False
    return (step - self.unsup_end) % self.config.reward.num_interact == 0

  def before_chunk(self, ts, step: int):
    """Runs a feedback session when one is due at ``step``; returns the new
    state and one dict of session metrics per seed (empty where none ran)."""
    num_seeds = self.run.num_seeds
    if not self.session_due(step):
      return ts, [{} for _ in range(num_seeds)]
    active = self.labels_left(ts)
    if not active.any():
      return ts, [{} for _ in range(num_seeds)]
    if self.waits_for_human:
      ts, metrics = self._human_session(ts, step)
    else:
      ts, metrics = self.feedback(*self.feedback_args(ts, step))
    self.check_feedback(ts)
    per_seed = chunks.host_metrics(metrics, num_seeds)
    return ts, [m if ran else {} for m, ran in zip(per_seed, active)]

  # -- a person as the teacher (reward.teacher = "human") -------------------
  def open(self, workdir: str, should_stop=lambda: False,
           before_session=lambda: None) -> None:
    """Starts the label server when a person labels (nothing otherwise);
    ``should_stop`` is polled while waiting for labels, ``before_session``
    called before each session (the trainer flushes metrics.csv, which the
    page's learning curve reads)."""
    if not self.waits_for_human or self.human is not None:
      return
    from mrn_jax.human import server, teacher
    h = self.config.human
    try:
      self.human = teacher.HumanTeacher(
          workdir, self.config.task, host=h.host, port=h.port,
          width=h.video_width, height=h.video_height, fps=h.fps)
    except OSError as e:  # the port was taken since train() checked it
      raise config_lib.ConfigError(server.port_error(h.host, h.port, e)
                                   ) from None
    self.should_stop, self.before_session = should_stop, before_session

  def close(self) -> None:
    if self.human is not None:
      self.human.close()
      self.human = None

  def _human_session(self, ts, step: int):
    """A session labelled by a person: select (compiled), render, serve and
    wait on the host, then train (compiled). The budget caps the pairs
    shown; pairs are padded to ``reward_batch`` so one program serves every
    session."""
    import numpy as np
    if self.human is None:
      raise RuntimeError("reward.teacher='human' needs the label server: "
                         "call open(workdir) first (mrn_jax.train.train "
                         "does)")
    cfg = self.config
    _, key, first = self.feedback_args(ts, step)
    pbrl = ts.pbrl
    session_key, _, _ = jax.random.split(key, 3)
    selected = self.human_select(pbrl.reward, pbrl.prefs, pbrl.episodes,
                                  session_key, first)
    budget_left = cfg.reward.max_feedback - int(pbrl.total_feedback)
    shown = min(cfg.reward.reward_batch, budget_left)
    from mrn_jax.human import teacher
    pairs = {f: np.asarray(getattr(selected, f))[:shown]
             for f in teacher.PAIR_FIELDS}
    info = {"step": step, "labels_left": budget_left,
            "accuracy": float(pbrl.accuracy),
            "labelled_pairs": int(pbrl.prefs.count)}
    self.before_session()
    pairs, label, valid = self.human.label(
        int(pbrl.num_sessions), pairs, info, self.should_stop)
    pad = cfg.reward.reward_batch - len(label)
    padded = lambda x: np.concatenate([x, np.zeros((pad,) + x.shape[1:],
                                                   x.dtype)])
    batch = reward.SegmentPairs(**{f: padded(pairs[f])
                                   for f in ("obs0", "action0", "reward0",
                                             "obs1", "action1", "reward1")})
    return self.human_feedback(ts, key, first, batch, padded(label),
                                padded(valid))

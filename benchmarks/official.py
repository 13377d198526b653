"""The official PyTorch Meta-Reward-Net code vs mrn_jax, side by side.

Usage::

  python benchmarks/official.py --official_dir PATH [--rounds 2] [--repeats 5]
      [--quick] [--only update,bilevel,matmul] [--sizes dmc,metaworld]
      [--threads N] [--buffer N] [--out results.json]

``PATH`` is a checkout of the official code, the public GitHub repository
RyanLiu112/MRN (``git clone https://github.com/RyanLiu112/MRN PATH``). torch
is needed by this benchmark only, not by the project: ``pip install torch``
(a CPU build is enough).

Both sides run in this one process at the same shapes, in alternating rounds
(official, ours; then ours, official; ...), so a change of machine load hits
both alike. A round is one untimed call of each, then the median of
``--repeats`` timed calls. Sizes (``run.SIZES`` of ``benchmarks/run.py``):
``dmc`` obs 24, action 6, hidden 1024×2, batch 1024; ``metaworld`` obs 39,
action 4, hidden 256×3, batch 512. The official hyperparameters are read from
the checkout's ``config/agent/sac.yaml`` and ``config/train_MRN.yaml``, with
the per-domain overrides of its README's MRN commands (:data:`OVERRIDES`).

Rows:

* ``update``: official ``agent.sac.SACAgent.update(replay_buffer, logger,
  step, 1)``, as ``Workspace.run`` calls it every step: it samples its batch
  from the official ``replay_buffer.ReplayBuffer`` (filled once with random
  transitions through its ``add_batch``, ``--buffer`` of them, default the
  official capacity 1e6), then critic, actor and α Adam steps, and on even
  steps the target update. One timed sample is two consecutive calls (steps t
  and t + 1) halved, so the every-other-step target update is counted as in
  training. Ours: ``jax.jit(agent.update)`` on ``run._update_problem`` timed
  as ``run.bench_updates`` does (a fixed batch, no replay sampling).
  ``update_bf16`` is ours with ``sac.matmul_dtype = 'bfloat16'``, the
  trainer's ``auto`` choice on a CPU with native bf16 matmuls.
* ``bilevel_meta``: official ``train_MRN.Workspace.bilevel_update()``, the
  method ``Workspace.run`` calls every ``num_meta_steps`` steps in place of
  ``agent.update`` (always on an even step): replay sample, ensemble reward
  with grad, a fresh ``critic_old`` (orthogonal init) loaded from the critic,
  the pseudo SGD step (``utils.MetaOptim``), the outer cross-entropy on the
  last ``reward_batch`` = 10 labelled pairs, the reward Adam step, then the
  real critic, actor and α steps and the target update. Ours:
  ``mrn_jax.meta.meta_update`` jitted as ``run.bench_updates`` builds it (10
  pairs; batch, pairs and bootstrap made outside and closed over). That is
  the meta step alone, less work than the official call: compare like with
  like in ``bilevel_full``.
* ``bilevel_full``: the same official call against ours doing what it does:
  ``mrn_jax.offpolicy.reward_hooks.bilevel_sac_step``, the trainer's own bilevel step
  (``meta_update``, then one SAC critic step and ``finish_update`` on the
  new reward, bootstrap inside) less the trainer's replay sample;
  ``bilevel_full_bf16`` the same with bf16 matmuls. The buffer relabel that both
  training loops run after a bilevel step is not timed on either side.
* ``matmul``: one 2048² f32 matmul in torch and in jax (ms; GFLOP/s shown).

Shims (the math of every timed step is the official code, untouched). The
official code pins environment and tooling packages this benchmark does not
need; before importing it, :func:`install_shims` puts stub modules in
``sys.modules`` (always, whether or not the real ones are installed):

* ``gym``, ``gym.wrappers``, ``gym.wrappers.time_limit`` (``TimeLimit``),
  ``dmc2gym``, ``metaworld``, ``metaworld.envs``, ``metaworld.envs.mujoco``,
  ``metaworld.envs.mujoco.env_dict`` (``ALL_V1/V2_ENVIRONMENTS``, empty),
  ``rlkit``, ``rlkit.envs``, ``rlkit.envs.wrappers`` (``NormalizedBoxEnv``;
  the checkout's own copy imports gym): imported at the top of the official
  ``utils.py`` for ``make_env``/``make_metaworld_env`` only; no environment
  is made here. Their stand-ins raise if called.
* ``skimage``, ``skimage.util``, ``skimage.util.shape`` (``view_as_windows``):
  imported by ``utils.py`` for image augmentation, unused here.
* ``hydra``, ``hydra.utils``: ``hydra.utils.instantiate`` with hydra 0.11's
  semantics (import ``cfg["class"]``, call it with ``**cfg["params"]``),
  through which the agent builds its actor and critics and
  ``bilevel_update`` its fresh ``critic_old``; ``hydra.main`` is a no-op
  decorator (``train_MRN.py`` applies it at import).
* ``torch.utils.tensorboard`` (``SummaryWriter``) and ``termcolor``
  (``colored``): imported by ``logger.py``. The official ``Logger`` is used,
  made with ``save_tb=False`` (the official config logs to tensorboard; those
  writes are left out), so the writer is never made, and the console dump
  that colours text is never reached while timing. Every ``logger.log`` of a
  tensor still does its ``.item()`` as in training.

Not modules: ``Workspace`` is made with ``__new__`` (its ``__init__`` makes
the environment and writes into the working directory) and given the
attributes ``bilevel_update`` reads: ``cfg``, ``agent``, ``replay_buffer``,
``reward_model``, ``logger``, ``device``, ``step`` and an ``env`` stand-in
with ``observation_space.shape``/``action_space.shape`` (read by
``r_hat_critic_old``). The ``RewardModel`` is made as ``Workspace.__init__``
makes it but with ``capacity`` :data:`PREF_CAPACITY` (its default 5e5
preallocates two 5e5 × 50 × (obs + act) float32 arrays; ``bilevel_update``
reads only the last ``reward_batch`` rows), filled with random segments and
0/1 labels through its ``put_queries``.
"""

from __future__ import annotations

import argparse
import atexit
import inspect
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import types

import jax
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import run as ours  # noqa: E402  benchmarks/run.py, beside this file
from official_learning import harness  # noqa: E402  stdlib only

# Per-domain overrides of the official README's MRN commands (walker_walk;
# metaworld_door-open-v2); the rest comes from the checkout's yaml files.
OVERRIDES = {
    "dmc": dict(lr=5e-4, reward_batch=10, num_meta_steps=1000,
                batch_size=1024, hidden_dim=1024, hidden_depth=2),
    "metaworld": dict(lr=3e-4, reward_batch=10, num_meta_steps=10000,
                      batch_size=512, hidden_dim=256, hidden_depth=3),
}
PREF_CAPACITY = 1000  # rows of the official preference buffer (see above)
NUM_PREFS_STORED = 20  # labelled pairs put in it (>= reward_batch)
MATMUL_N = 2048
OFFICIAL_FILES = ("agent/sac.py", "train_MRN.py", "replay_buffer.py",
                  "reward_model.py", "utils.py", "logger.py",
                  "config/agent/sac.yaml", "config/train_MRN.yaml")


# -- setup -------------------------------------------------------------------
def require_torch():
  """Imports torch, or exits saying how to get it."""
  try:
    import torch  # pylint: disable=import-outside-toplevel
  except ImportError as e:
    sys.exit(f"torch is not importable ({e}). It is needed by this benchmark "
             "only, not by mrn_jax: install it with `pip install torch` (a "
             "CPU build is enough).")
  return torch


def check_official_dir(parser, path):
  """Exits via ``parser`` unless ``path`` holds the official code."""
  return harness.check_official_dir(parser, path, OFFICIAL_FILES)


class Config(dict):
  """A dict read by attribute too, as the official code reads its config."""

  def __getattr__(self, name):
    try:
      return self[name]
    except KeyError as e:
      raise AttributeError(name) from e

  def __setattr__(self, name, value):
    self[name] = value


def _unavailable(name):
  """A stand-in that raises if the official code ever calls it."""
  def stub(*args, **kwargs):
    raise RuntimeError(f"{name} is shimmed by benchmarks/official.py: no "
                       "environments or tensorboard here")
  return stub


def _hydra_get_class(path):
  module, _, name = path.rpartition(".")
  return getattr(__import__(module, fromlist=[name]), name)


def _hydra_instantiate(config, *args, **kwargs):
  """hydra 0.11's ``instantiate``: ``cfg["class"](*args, **cfg["params"])``."""
  params = dict(config.get("params") or {})
  params.update(kwargs)
  return _hydra_get_class(config["class"])(*args, **params)


def _shim(name, **attrs):
  """Puts a stub module ``name`` (and its parents) in ``sys.modules``."""
  parts = name.split(".")
  for i in range(1, len(parts) + 1):
    full = ".".join(parts[:i])
    if full not in sys.modules or i == len(parts):
      module = types.ModuleType(full)
      module.__file__ = f"<shim of {full} by benchmarks/official.py>"
      sys.modules[full] = module
      if i > 1:
        setattr(sys.modules[".".join(parts[:i - 1])], parts[i - 1], module)
  sys.modules[name].__dict__.update(attrs)


def install_shims():
  """The stub modules listed in the module docstring (torch imported)."""
  _shim("gym.wrappers.time_limit", TimeLimit=_unavailable("TimeLimit"))
  _shim("dmc2gym", make=_unavailable("dmc2gym.make"))
  _shim("metaworld.envs.mujoco.env_dict", ALL_V1_ENVIRONMENTS={},
        ALL_V2_ENVIRONMENTS={})
  _shim("rlkit.envs.wrappers", NormalizedBoxEnv=_unavailable(
      "NormalizedBoxEnv"))
  _shim("skimage.util.shape", view_as_windows=_unavailable("view_as_windows"))
  _shim("hydra.utils", instantiate=_hydra_instantiate,
        get_class=_hydra_get_class)
  sys.modules["hydra"].main = lambda *a, **k: (lambda fn: fn)
  _shim("termcolor", colored=lambda text, *a, **k: text)
  _shim("torch.utils.tensorboard", SummaryWriter=_unavailable(
      "SummaryWriter"))


def import_official(official_dir, torch):
  """Imports the official modules this benchmark drives, from the checkout."""
  assert "torch.utils" in sys.modules, torch
  install_shims()
  sys.path.insert(0, official_dir)
  import agent.sac  # pylint: disable=import-outside-toplevel
  import logger  # pylint: disable=import-outside-toplevel
  import replay_buffer  # pylint: disable=import-outside-toplevel
  import reward_model  # pylint: disable=import-outside-toplevel
  import train_MRN  # pylint: disable=import-outside-toplevel
  import utils  # pylint: disable=import-outside-toplevel
  mods = types.SimpleNamespace(sac=agent.sac, logger=logger,
                               replay_buffer=replay_buffer,
                               reward_model=reward_model,
                               train_MRN=train_MRN, utils=utils)
  for name, module in vars(mods).items():
    if not os.path.abspath(module.__file__).startswith(official_dir):
      sys.exit(f"imported {name} from {module.__file__}, not from "
               f"{official_dir}: a module of that name shadows it")
  return mods


_NUMBER = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def _numbers(tree):
  """YAML leaves like ``1e-4`` as floats (PyYAML reads them as strings;
  the official code's OmegaConf reads them as numbers)."""
  if isinstance(tree, dict):
    return {k: _numbers(v) for k, v in tree.items()}
  if isinstance(tree, list):
    return [_numbers(v) for v in tree]
  if isinstance(tree, str) and _NUMBER.match(tree):
    return float(tree)
  return tree


def load_yaml(official_dir, *path):
  import yaml  # pylint: disable=import-outside-toplevel
  with open(os.path.join(official_dir, "config", *path)) as f:
    return _numbers(yaml.safe_load(f))


def official_config(official_dir, size):
  """(agent config, Workspace config, train_MRN.yaml) for ``size``."""
  agent_yaml = load_yaml(official_dir, "agent", "sac.yaml")
  train = load_yaml(official_dir, "train_MRN.yaml")
  o, s = OVERRIDES[size], ours.SIZES[size]
  assert tuple(s["hidden"]) == (o["hidden_dim"],) * o["hidden_depth"], size
  assert s["batch"] == o["batch_size"], size

  def net(key, **extra):
    return Config({"class": agent_yaml[key]["class"], "params": Config(
        obs_dim=s["obs"], action_dim=s["act"], hidden_dim=o["hidden_dim"],
        hidden_depth=o["hidden_depth"], **extra)})

  critic_cfg = net("double_q_critic")
  actor_cfg = net("diag_gaussian_actor", log_std_bounds=agent_yaml[
      "diag_gaussian_actor"]["params"]["log_std_bounds"])
  params = Config(agent_yaml["agent"]["params"])
  params.update(obs_dim=s["obs"], action_dim=s["act"],
                action_range=[-1.0, 1.0], critic_cfg=critic_cfg,
                actor_cfg=actor_cfg, actor_lr=o["lr"], critic_lr=o["lr"],
                batch_size=o["batch_size"])
  for k in ("actor_update_frequency", "critic_target_update_frequency"):
    params[k] = int(params[k])
  agent_cfg = Config({"class": agent_yaml["agent"]["class"],
                      "params": params})
  workspace_cfg = Config(agent=agent_cfg, reward_batch=o["reward_batch"],
                         outer_weight=train["outer_weight"],
                         num_meta_steps=o["num_meta_steps"])
  return agent_cfg, workspace_cfg, train


# -- the official side -------------------------------------------------------
def _fill_replay(mods, s, capacity, device):
  """The official buffer, full of random transitions, via its add_batch."""
  rng = np.random.default_rng(0)
  buffer = mods.replay_buffer.ReplayBuffer((s["obs"],), (s["act"],), capacity,
                                           device, window=capacity)
  f32 = np.float32
  buffer.add_batch(
      rng.standard_normal((capacity, s["obs"]), f32),
      rng.uniform(-1, 1, (capacity, s["act"])).astype(f32),
      rng.standard_normal((capacity, 1), f32),
      rng.standard_normal((capacity, s["obs"]), f32),
      np.zeros((capacity, 1), f32), np.zeros((capacity, 1), f32))
  assert len(buffer) == capacity
  return buffer


def _reward_model(mods, s, workspace_cfg, train):
  """As ``Workspace.__init__`` makes it (but PREF_CAPACITY rows), with
  NUM_PREFS_STORED random labelled pairs."""
  model = mods.reward_model.RewardModel(
      s["obs"], s["act"], ensemble_size=int(train["ensemble_size"]),
      size_segment=int(train["segment"]), activation=train["activation"],
      lr=train["reward_lr"], mb_size=workspace_cfg.reward_batch,
      large_batch=int(train["large_batch"]),
      label_margin=train["label_margin"], teacher_beta=train["teacher_beta"],
      teacher_gamma=train["teacher_gamma"],
      teacher_eps_mistake=train["teacher_eps_mistake"],
      teacher_eps_skip=train["teacher_eps_skip"],
      teacher_eps_equal=train["teacher_eps_equal"], capacity=PREF_CAPACITY)
  rng = np.random.default_rng(1)
  shape = (NUM_PREFS_STORED, int(train["segment"]), s["obs"] + s["act"])
  model.put_queries(rng.standard_normal(shape, np.float32),
                    rng.standard_normal(shape, np.float32),
                    rng.integers(0, 2, (NUM_PREFS_STORED, 1)).astype(
                        np.float32))
  return model


def make_official(mods, official_dir, size, capacity, device):
  """The official agent, buffer, reward model, logger and a Workspace."""
  mods.utils.set_seed_everywhere(0)
  agent_cfg, workspace_cfg, train = official_config(official_dir, size)
  s = ours.SIZES[size]
  log_dir = tempfile.mkdtemp(prefix="mrn_official_logs_")
  atexit.register(shutil.rmtree, log_dir, True)
  ws = mods.train_MRN.Workspace.__new__(mods.train_MRN.Workspace)
  ws.cfg = workspace_cfg
  ws.device = device
  agent_cfg.params.device = device.type  # the yaml's ${device}
  leftover = {k: v for k, v in agent_cfg.params.items()
              if isinstance(v, str) and ("${" in v or v == "???")}
  assert not leftover, leftover
  ws.agent = _hydra_instantiate(agent_cfg)
  ws.replay_buffer = _fill_replay(mods, s, capacity, device)
  ws.reward_model = _reward_model(mods, s, workspace_cfg, train)
  ws.logger = mods.logger.Logger(log_dir, save_tb=False,
                                 log_frequency=int(train["log_frequency"]),
                                 agent="sac")
  ws.env = types.SimpleNamespace(
      observation_space=types.SimpleNamespace(shape=(s["obs"],)),
      action_space=types.SimpleNamespace(shape=(s["act"],)))
  # First step of MRN's reward-learning phase (after seed + unsup steps).
  ws.step = int(train["num_seed_steps"] + train["num_unsup_steps"])
  return ws


def official_commit(official_dir):
  """HEAD of the checkout, or None if it is not a git work tree."""
  try:
    return subprocess.run(["git", "-C", official_dir, "rev-parse", "HEAD"],
                          capture_output=True, text=True, check=True,
                          timeout=30).stdout.strip()
  except (OSError, subprocess.SubprocessError):
    return None


def _sync(torch, device):
  if device.type == "cuda":
    torch.cuda.synchronize()


def official_update(ws, torch):
  """One timed sample: ``agent.update`` at steps t, t + 1 (2 calls)."""
  def call():
    for _ in range(2):
      ws.step += 1
      ws.agent.update(ws.replay_buffer, ws.logger, ws.step, 1)
    _sync(torch, ws.device)
  return call, 2


def official_bilevel(ws, torch):
  """One timed sample: ``Workspace.bilevel_update`` at the next multiple of
  ``num_meta_steps`` (as ``Workspace.run`` calls it)."""
  n = ws.cfg.num_meta_steps

  def call():
    ws.step = (ws.step // n + 1) * n
    ws.bilevel_update()
    _sync(torch, ws.device)
  return call, 1


def _snapshot(ws):
  a = ws.agent
  groups = {"critic": a.critic, "actor": a.actor, "target": a.critic_target}
  snap = {k: [p.detach().clone() for p in m.parameters()]
          for k, m in groups.items()}
  snap["log_alpha"] = [a.log_alpha.detach().clone()]
  snap["reward"] = [p.detach().clone() for p in ws.reward_model.paramlst]
  return snap


def _changed(torch, before, after):
  return {k: any(not torch.equal(x, y) for x, y in zip(before[k], after[k]))
          for k in before}


def _where(fn):
  """``Class.method (file.py:line)`` of an official function."""
  line = inspect.getsourcelines(fn)[1]
  source = os.path.basename(inspect.getsourcefile(fn))
  return f"{fn.__qualname__} ({source}:{line})"


def check_official_update(ws, torch):
  """One official update at an even step must move critic, actor, α and
  target (and not the reward model). Returns the timed function's name."""
  step = ws.step + 1 + (ws.step + 1) % 2  # the next even step
  before = _snapshot(ws)
  ws.agent.update(ws.replay_buffer, ws.logger, step, 1)
  ws.step = step
  changed = _changed(torch, before, _snapshot(ws))
  want = {"critic": True, "actor": True, "target": True, "log_alpha": True,
          "reward": False}
  if changed != want:
    sys.exit(f"official update did not do a full step: changed {changed}")
  name = _where(type(ws.agent).update)
  print(f"  timed (official update): {name}; one call at step {step} "
        "changed critic, actor, log_alpha, target", flush=True)
  return name


def check_official_bilevel(ws, torch, mods):
  """One official bilevel step must move the reward model, critic, actor,
  α and target; and ``Workspace.run`` must be what calls it."""
  run_source = inspect.getsource(mods.train_MRN.Workspace.run)
  if "self.bilevel_update()" not in run_source:
    sys.exit("train_MRN.Workspace.run does not call self.bilevel_update()")
  before = _snapshot(ws)
  official_bilevel(ws, torch)[0]()
  changed = _changed(torch, before, _snapshot(ws))
  if not all(changed.values()):
    sys.exit(f"official bilevel_update did not do a full step: {changed}")
  name = _where(mods.train_MRN.Workspace.bilevel_update)
  print(f"  timed (official bilevel): {name}, called by Workspace.run every "
        f"num_meta_steps; one call at step {ws.step} changed reward model, "
        "critic, actor, log_alpha, target", flush=True)
  return name


# -- our side ----------------------------------------------------------------
def ours_update(size, matmul_dtype="float32"):
  """``jax.jit(agent.update)`` as ``run.bench_updates`` times it."""
  agent, state, batch, _ = ours._update_problem(size, matmul_dtype)
  update = jax.jit(agent.update)
  key = jax.random.PRNGKey(3)
  return (lambda: jax.block_until_ready(update(state, batch, key))), 1


def ours_meta(size, matmul_dtype="float32"):
  """``meta.meta_update`` jitted as ``run.bench_updates`` builds it."""
  step, args = ours.meta_problem(size, matmul_dtype)
  return (lambda: jax.block_until_ready(step(*args))), 1


def ours_bilevel_full(size, matmul_dtype="float32"):
  """Our whole bilevel step, ``reward_hooks.bilevel_sac_step`` (meta_update,
  then one SAC step on the new reward; the trainer's step less its replay
  sample and relabel), on run.py's problem and its 10 pairs."""
  # pylint: disable=import-outside-toplevel
  from mrn_jax import reward
  from mrn_jax.offpolicy import reward_hooks
  agent, state, batch, learner = ours._update_problem(size, matmul_dtype)
  optimizer = reward.make_reward_optimizer(3e-4)
  step = jax.jit(lambda rp, ro, st, b, p, k: reward_hooks.bilevel_sac_step(
      agent, optimizer, rp, ro, st, b, p, *jax.random.split(k),
      inner_lr=5e-4, outer_weight=0.1))
  args = (learner.params, learner.opt_state, state, batch,
          ours.ten_pairs(batch), jax.random.PRNGKey(3))
  return (lambda: jax.block_until_ready(step(*args))), 1


# -- matmul ------------------------------------------------------------------
def torch_matmul(torch, device):
  gen = torch.Generator().manual_seed(0)
  a, b = (torch.randn(MATMUL_N, MATMUL_N, generator=gen).to(device)
          for _ in range(2))

  def call():
    _ = a @ b
    _sync(torch, device)
  return call, 1


def jax_matmul():
  k = jax.random.split(jax.random.PRNGKey(0))
  a, b = (jax.random.normal(x, (MATMUL_N, MATMUL_N)) for x in k)
  f = jax.jit(lambda x, y: x @ y)
  return (lambda: jax.block_until_ready(f(a, b))), 1


# -- timing ------------------------------------------------------------------
def time_rounds(label, entries, rounds, repeats):
  """Alternating rounds over ``entries`` {side: (fn, calls per fn)}.

  The order flips every round. In a round each side gets one untimed call
  (it absorbs the switch from the other framework), then the median of
  ``repeats`` calls, divided by the calls per fn.

  Returns:
    {side: [ms per call, one per round]}.
  """
  for fn, _ in entries.values():
    fn()  # warm-up: jax compiles, torch allocates
  out = {side: [] for side in entries}
  sides = list(entries)
  for r in range(rounds):
    for side in (sides if r % 2 == 0 else sides[::-1]):
      fn, calls = entries[side]
      fn()
      out[side].append(1e3 * ours.median_time(fn, repeats) / calls)
    cells = ", ".join(f"{s} {out[s][-1]:.2f} ms" for s in sides)
    print(f"  {label} round {r + 1}/{rounds}: {cells}", flush=True)
  return out


def _row(quantity, size, official, mine, timed):
  ratio = statistics.median(mine) / statistics.median(official)
  return dict(quantity=quantity, size=size, official_ms=official,
              ours_ms=mine, ratio=ratio, timed=timed)


def bench_size(size, parts, mods, args, torch, device):
  """Rows for one size: update, bilevel_meta, bilevel_full."""
  rows = []
  if not parts & {"update", "bilevel"}:
    return rows
  print(f"{size}: building the official agent, buffer "
        f"({args.buffer} transitions) and reward model", flush=True)
  ws = make_official(mods, args.official_dir, size, args.buffer, device)
  if "update" in parts:
    timed = check_official_update(ws, torch)
    t = time_rounds(f"update {size}", {
        "official": official_update(ws, torch), "ours": ours_update(size),
        "ours_bf16": ours_update(size, "bfloat16")}, args.rounds, args.repeats)
    rows.append(_row("update", size, t["official"], t["ours"],
                     {"official": timed, "ours": "jax.jit(SAC.update)"}))
    rows.append(_row("update_bf16", size, t["official"], t["ours_bf16"],
                     {"official": timed, "ours": "jax.jit(SAC.update), "
                      "sac.matmul_dtype=bfloat16"}))
  if "bilevel" in parts:
    timed = check_official_bilevel(ws, torch, mods)
    t = time_rounds(f"bilevel {size}",
                    {"official": official_bilevel(ws, torch),
                     "ours_meta": ours_meta(size),
                     "ours_full": ours_bilevel_full(size),
                     "ours_full_bf16": ours_bilevel_full(size, "bfloat16")},
                    args.rounds, args.repeats)
    rows.append(_row("bilevel_meta", size, t["official"], t["ours_meta"],
                     {"official": timed,
                      "ours": "jax.jit(meta.meta_update) as run.py"}))
    rows.append(_row("bilevel_full", size, t["official"], t["ours_full"],
                     {"official": timed,
                      "ours": "jax.jit(meta_update + critic_step + "
                              "finish_update)"}))
    rows.append(_row("bilevel_full_bf16", size, t["official"],
                     t["ours_full_bf16"],
                     {"official": timed, "ours": "the same, "
                      "sac.matmul_dtype=bfloat16"}))
  return rows


def bench_matmul(args, torch, device):
  print(f"matmul {MATMUL_N}² f32", flush=True)
  t = time_rounds("matmul", {"official": torch_matmul(torch, device),
                             "ours": jax_matmul()}, args.rounds, args.repeats)
  return _row("matmul", f"{MATMUL_N}²", t["official"], t["ours"],
              {"official": "torch a @ b", "ours": "jax.jit(a @ b)"})


# -- output ------------------------------------------------------------------
def _gflops(ms):
  return 2.0 * MATMUL_N**3 / (ms * 1e-3) / 1e9


def _cells(row, side):
  cell = ", ".join(f"{v:.2f}" for v in row[side])
  if row["quantity"] == "matmul":
    cell += " (" + ", ".join(f"{_gflops(v):.0f}" for v in row[side]) \
        + " GFLOP/s)"
  return cell


def print_table(rows):
  print("\n| quantity | size | official ms (per round) | ours ms (per round) "
        "| ours/official |\n|---|---|---|---|---|")
  for row in rows:
    print(f"| {row['quantity']} | {row['size']} | {_cells(row, 'official_ms')}"
          f" | {_cells(row, 'ours_ms')} | {row['ratio']:.3g} |")


def parse_args(argv):
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--official_dir", default="",
                      help="checkout of github RyanLiu112/MRN (required)")
  parser.add_argument("--rounds", type=int, default=None,
                      help="alternating rounds (default 2; 1 with --quick)")
  parser.add_argument("--repeats", type=int, default=None,
                      help="timed calls per round, median taken (default 5; "
                      "1 with --quick)")
  parser.add_argument("--quick", action="store_true",
                      help="smoke run: 1 round, 1 repeat, 1e5 transitions")
  parser.add_argument("--only", default="update,bilevel,matmul",
                      help="comma-separated subset of update,bilevel,matmul")
  parser.add_argument("--sizes", default="dmc,metaworld",
                      help="comma-separated subset of dmc,metaworld")
  parser.add_argument("--threads", type=int, default=0,
                      help="torch threads (default os.cpu_count())")
  parser.add_argument("--buffer", type=int, default=None,
                      help="transitions in the official replay buffer "
                      "(default 1e6, the official capacity; 1e5 with "
                      "--quick)")
  parser.add_argument("--out", default="", help="write the JSON here")
  args = parser.parse_args(argv)
  args.official_dir = check_official_dir(parser, args.official_dir)
  args.rounds = args.rounds or (1 if args.quick else 2)
  args.repeats = args.repeats or (1 if args.quick else 5)
  args.buffer = args.buffer or (100_000 if args.quick else 1_000_000)
  args.parts = set(args.only.split(","))
  args.size_list = args.sizes.split(",")
  bad = (args.parts - {"update", "bilevel", "matmul"}) | (
      set(args.size_list) - set(ours.SIZES))
  if bad:
    parser.error(f"unknown --only/--sizes entries: {', '.join(sorted(bad))}")
  return args


def main(argv=None):
  args = parse_args(argv)
  torch = require_torch()
  torch.set_num_threads(args.threads or os.cpu_count())
  # As train_MRN.py (and reward_model.py at import) choose it.
  device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
  mods = import_official(args.official_dir, torch)
  info = dict(torch_version=torch.__version__,
              torch_threads=torch.get_num_threads(), torch_device=str(device),
              jax_version=jax.__version__, jax_backend=jax.default_backend(),
              jax_device=jax.devices()[0].device_kind,
              cpu_count=os.cpu_count(),
              official_commit=official_commit(args.official_dir),
              rounds=args.rounds,
              repeats=args.repeats, replay_transitions=args.buffer)
  print(f"torch {info['torch_version']} on {device}, "
        f"{info['torch_threads']} threads; jax {info['jax_version']} on "
        f"{info['jax_backend']} ({info['jax_device']}); {args.rounds} "
        f"rounds × median of {args.repeats}; official code at "
        f"{info['official_commit'] or args.official_dir}", flush=True)
  rows = []
  for size in args.size_list:
    rows += bench_size(size, args.parts, mods, args, torch, device)
  if "matmul" in args.parts:
    rows.append(bench_matmul(args, torch, device))
  print_table(rows)
  if args.out:
    with open(args.out, "w") as f:
      json.dump({**info, "rows": rows}, f, indent=1)
  return rows


if __name__ == "__main__":
  sys.exit(0 if main() else 1)

"""On-policy PPO and PrefPPO (B-Pref) on MJX envs, in pure JAX.

Public API::

    from mrn_jax.ppo import PPOTrainer, PPOState, validate_ppo
    from mrn_jax.ppo import losses   # gae, clipped_surrogate_loss, value_loss, ...

``PPOTrainer(config)`` duck-types :class:`mrn_jax.train.Trainer`, so
:func:`mrn_jax.train.train` can drive it; configs come from
``experiments/configs/ppo.py`` and ``experiments/configs/prefppo.py``
(PrefPPO's phases: :class:`PrefPPOPhases`).
"""

from mrn_jax.ppo import losses
from mrn_jax.ppo.config import validate_ppo
from mrn_jax.ppo.learner import PPO, Batch, PPOConfig
from mrn_jax.ppo.networks import RunningStats
from mrn_jax.ppo.prefppo import PrefPPOPhases, VisitedStates
from mrn_jax.ppo.rollout import REWARD_FNS, Transition, learned_reward
from mrn_jax.ppo.rollout import true_reward
from mrn_jax.ppo.trainer import PPOState, PPOTrainer

__all__ = ["losses", "validate_ppo", "PPO", "Batch", "PPOConfig",
           "RunningStats", "PrefPPOPhases", "VisitedStates", "REWARD_FNS",
           "Transition", "learned_reward", "true_reward", "PPOState",
           "PPOTrainer"]

"""On-policy PPO (and, later, PrefPPO's learner) on MJX envs, in pure JAX.

Public API::

    from mrn_jax.ppo import PPOTrainer, PPOState, validate_ppo
    from mrn_jax.ppo import losses   # gae, clipped_surrogate_loss, value_loss, ...

``PPOTrainer(config)`` duck-types :class:`mrn_jax.train.Trainer`, so
:func:`mrn_jax.train.train` can drive it; configs come from
``experiments/configs/ppo.py``.
"""

from mrn_jax.ppo import losses
from mrn_jax.ppo.config import validate_ppo
from mrn_jax.ppo.learner import PPO, Batch, PPOConfig
from mrn_jax.ppo.networks import RunningStats
from mrn_jax.ppo.rollout import REWARD_FNS, Transition, true_reward
from mrn_jax.ppo.trainer import PPOState, PPOTrainer

__all__ = ["losses", "validate_ppo", "PPO", "Batch", "PPOConfig",
           "RunningStats", "REWARD_FNS", "Transition", "PPOState", "PPOTrainer",
           "true_reward"]

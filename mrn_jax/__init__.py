"""mrn_jax: preference-based RL (PEBBLE, Meta-Reward-Net) in JAX on MJX.

Public API::

    from mrn_jax import meta_update, meta_loss, MetaBatch, PreferenceBatch
    from mrn_jax import envs          # envs.make(name, num_envs=...), list_tasks()
"""

from mrn_jax import xla_flags

xla_flags.apply()  # before any JAX computation: XLA reads it once

# pylint: disable=wrong-import-position
from mrn_jax import envs
from mrn_jax.meta import (MetaBatch, PreferenceBatch, check_labels, meta_loss,
                          meta_update, pseudo_critic_params)

__all__ = ["envs", "MetaBatch", "PreferenceBatch", "check_labels", "meta_loss",
           "meta_update", "pseudo_critic_params"]

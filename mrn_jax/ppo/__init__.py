"""On-policy PPO and PrefPPO (B-Pref) on MJX envs, in pure JAX: the PPO family.

Modules::

    from mrn_jax.ppo import trainer   # trainer.PPOTrainer(config), PPOState
    from mrn_jax.ppo import losses    # gae, clipped_surrogate_loss, value_loss, ...
    from mrn_jax.ppo import prefppo   # PrefPPO's reward phases

The package imports none of them, so importing one (e.g. ``ppo.config``,
which :mod:`mrn_jax.config` uses) does not import the trainer. Configs come
from ``experiments/configs/ppo.py`` and ``experiments/configs/prefppo.py``.
"""

"""mrn_jax: preference-based RL (PEBBLE, Meta-Reward-Net) in JAX on MJX."""

from mrn_jax import envs

__all__ = ["envs"]

"""Reinforcement learners that know nothing of preferences."""

from mrn_jax.rl.sac import SAC, SACConfig, SACState, Transition, make_sac

__all__ = ["SAC", "SACConfig", "SACState", "Transition", "make_sac"]

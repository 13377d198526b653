"""Environments: the task registry and the MJX tasks it builds."""

from mrn_jax.envs.registry import get_spec, list_tasks, make, register, task_config

__all__ = ["get_spec", "list_tasks", "make", "register", "task_config"]

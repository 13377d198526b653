"""The error a bad config raises and the field checks every validator uses.

A leaf: it imports nothing of mrn_jax, so the run-wide validation
(:mod:`mrn_jax.config`) and each family's (e.g. :mod:`mrn_jax.ppo.config`)
share it without importing each other.
"""

from __future__ import annotations


class ConfigError(ValueError):
  """A config field has a bad value; the message names the field."""


def check(ok: bool, field: str, message: str) -> None:
  """Raises :class:`ConfigError` ``config.<field>: <message>`` unless ``ok``."""
  if not ok:
    raise ConfigError(f"config.{field}: {message}")


def positive_int(config, field: str) -> None:
  """``config.<field>`` (dotted) must be an int > 0 (a bool is not one)."""
  value = config
  for part in field.split("."):
    value = value[part]
  check(isinstance(value, int) and not isinstance(value, bool) and value > 0,
        field, f"must be a positive integer, got {value!r}")

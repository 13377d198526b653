"""``gym.spaces``: gymnasium's spaces (Box.sample/seed/contains as used)."""

from gymnasium.spaces import Box, Discrete, Space  # noqa: F401

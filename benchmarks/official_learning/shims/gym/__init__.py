"""The slice of old gym (0.17-era API) that the official MRN scripts use.

The official code was written against gym's old API: ``reset() -> obs`` and
``step(a) -> (obs, reward, done, info)``. It uses ``gym.Env`` (the base of the
checkout's ``rlkit`` ``ProxyEnv``), ``gym.spaces.Box`` and
``gym.wrappers.time_limit.TimeLimit``. This package gives exactly those, with
the old semantics, on top of gymnasium's spaces (gymnasium comes with
metaworld 3.1.1). It is put ahead of site-packages on PYTHONPATH by the
harness; the real gym is not installed in the harness venv.
"""

from gym import spaces  # noqa: F401
from gym.core import Env, Wrapper  # noqa: F401
from gym import wrappers  # noqa: F401

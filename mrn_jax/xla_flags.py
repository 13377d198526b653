"""XLA CPU flags mrn_jax needs, set in ``XLA_FLAGS`` when it is imported.

XLA reads ``XLA_FLAGS`` once, when its backend starts, so ``import mrn_jax``
must come before the first JAX computation for these to take effect. A flag
the user already set in ``XLA_FLAGS`` is left as the user set it.

``--xla_cpu_use_fusion_emitters=false``: XLA CPU's fusion emitters make the
forward kinematics of a long chain of hinge joints grow steeply with its
length (MJX's ``kinematics`` of 12 nested hinges: 7.7 ms against 0.56 ms
without them on one core; the Sawyer arm of the Meta-world tasks is such a
chain, and its env step ran 3 steps/s against 687). The flag is CPU-only; a
GPU run is unchanged.
"""

from __future__ import annotations

import os

FLAGS = {"--xla_cpu_use_fusion_emitters": "false"}


def apply(environ=os.environ, flags=None) -> str:
  """Adds each of ``flags`` the user has not set to ``XLA_FLAGS``.

  Args:
    environ: the environment whose ``XLA_FLAGS`` changes.
    flags: flag -> value; :data:`FLAGS` by default.

  Returns:
    The new value of ``XLA_FLAGS``.
  """
  words = environ.get("XLA_FLAGS", "").split()
  present = {w.split("=", 1)[0] for w in words}
  words += [f"{flag}={value}" for flag, value in (flags or FLAGS).items()
            if flag not in present]
  environ["XLA_FLAGS"] = " ".join(words)
  return environ["XLA_FLAGS"]

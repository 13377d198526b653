"""Test-session setup: XLA's CPU flags before JAX creates its backend."""

from mrn_jax import xla_flags

xla_flags.use_single_threaded_eigen()

"""benchmarks/xla_options.py: every option's XLA_FLAGS is made of flags XLA
reads (a word without a leading ``--`` is silently ignored), and a stray
word is refused before a subprocess runs."""

import os
import subprocess
import sys

import pytest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(
    os.path.abspath(__file__))), "benchmarks"))
import xla_options  # pylint: disable=g-import-not-at-top,wrong-import-position


@pytest.mark.parametrize("name", sorted(xla_options.OPTIONS))
def test_every_xla_flags_word_starts_with_two_dashes(name):
  words = xla_options.OPTIONS[name].split()
  assert all(w.startswith("--xla_") for w in words), words


def test_a_stray_word_is_refused_before_running(monkeypatch):
  monkeypatch.setitem(xla_options.OPTIONS, "bad",
                      "--xla_cpu_use_xnnpack=false xla_cpu_enable_fast_math")

  def no_subprocess(*args, **kwargs):
    raise AssertionError("ran a subprocess")
  monkeypatch.setattr(xla_options.subprocess, "run", no_subprocess)
  with pytest.raises(ValueError, match="would be ignored by XLA"):
    xla_options.run_option("bad", repeats=1)


def test_mrn_jax_adds_its_xla_flags_and_keeps_the_users():
  """``import mrn_jax`` turns XLA CPU's fusion emitters off (the Sawyer
  arm's kinematics ran 200x slower under them) unless the user set the flag,
  and keeps the user's other flags."""
  from mrn_jax import xla_flags  # pylint: disable=import-outside-toplevel
  env = {"XLA_FLAGS": "--xla_force_host_platform_device_count=2"}
  assert xla_flags.apply(env).split() == [
      "--xla_force_host_platform_device_count=2",
      "--xla_cpu_use_fusion_emitters=false"]
  env = {"XLA_FLAGS": "--xla_cpu_use_fusion_emitters=true"}
  assert xla_flags.apply(env) == "--xla_cpu_use_fusion_emitters=true"
  assert xla_flags.apply({}) == "--xla_cpu_use_fusion_emitters=false"


def test_the_flag_is_set_before_jax_starts():
  """In a fresh process, importing mrn_jax sets it, and XLA accepts it (an
  unknown flag aborts the backend's start)."""
  code = ("import mrn_jax, os, jax.numpy as jnp; "
          "print(float(jnp.ones(3).sum())); print(os.environ['XLA_FLAGS'])")
  env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
  out = subprocess.run([sys.executable, "-c", code], env=env, check=True,
                       capture_output=True, text=True).stdout.split("\n")
  assert out[0] == "3.0"
  assert "--xla_cpu_use_fusion_emitters=false" in out[1]

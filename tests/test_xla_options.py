"""benchmarks/xla_options.py: every option's XLA_FLAGS is made of flags XLA
reads (a word without a leading ``--`` is silently ignored), and a stray
word is refused before a subprocess runs."""

import os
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

"""The SAC update under each XLA CPU option, against matmul floors.

Usage::

  python benchmarks/xla_options.py [--rounds 2] [--options a,b] [--out f.json]

XLA reads ``XLA_FLAGS`` once, when the backend starts, so every option runs
in a fresh subprocess; the options are run in turn, ``--rounds`` times, and
the median of each number is reported (a change of machine load hits all
options alike). For each option and each update size of ``run.py`` (the DMC
1024×2 critic with batch 1024, the Meta-world 256×3 with batch 512) the
child measures:

* the floor: FLOP/s of a chain of (batch × hidden) @ (hidden × hidden)
  matmuls, the update's own shape, in float32 and in bfloat16 with float32
  accumulation;
* the SAC update (``jax.jit(agent.update)``) with float32 matmuls and with
  ``matmul_dtype='bfloat16'``, and its FLOP count, so ``ratio`` = update
  time / (FLOPs / floor);
* what the flag did to the program: how many dots XLA handed to YNNPACK,
  oneDNN or XNNPACK, and whether the optimised HLO differs from the default
  one. An option whose HLO and timings equal the default's was ignored.

The table reports each update against two floors: this option's own f32
matmul rate, and the best f32 rate any option reached in this run.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys

# name: XLA_FLAGS. Each flag exists in jaxlib 0.10.2 (an unknown one aborts).
OPTIONS = {
    "default": "",
    "ynn_off": "--xla_cpu_experimental_ynn_fusion_type=",
    "ynn_all": ("--xla_cpu_experimental_ynn_fusion_type="
                "individual_dot,dot,eltwise,reduce"),
    "onednn": ("--xla_cpu_use_onednn=true "
               "--xla_cpu_experimental_onednn_custom_call=true"),
    "onednn_fusion": "--xla_cpu_experimental_onednn_fusion_type=dot",
    "xnnpack_off": "--xla_cpu_use_xnnpack=false",
    "xnn_fusion": ("--xla_cpu_experimental_xnn_fusion_type=dot "
                   "--xla_cpu_experimental_ynn_fusion_type="),
    "vector_512": "--xla_cpu_prefer_vector_width=512",
    "fast_math": "--xla_cpu_enable_fast_math=true",
}
SIZES = ("dmc", "metaworld")
LIBRARY_MARKERS = {"ynn": '"kind":"__ynn_fusion"', "onednn": "__onednn",
                   "xnn": '"kind":"__xnn_fusion"'}


def _child(repeats: int) -> dict:
  """Runs in the subprocess (``XLA_FLAGS`` already set): all measurements."""
  import jax
  import jax.numpy as jnp
  sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
  import run  # benchmarks/run.py: the update problems
  import timing  # benchmarks/timing.py: FLOP counts
  out = {}
  for size in SIZES:
    s = run.SIZES[size]
    hidden, batch = s["hidden"][0], s["batch"]
    for dtype_name, dtype in (("f32", jnp.float32), ("bf16", jnp.bfloat16)):
      out[f"floor_gflops/{size}/{dtype_name}"] = run.matmul_rate(
          repeats, rows=batch, inner=hidden, dtype=dtype) / 1e9
      agent, state, tbatch, _ = run._update_problem(
          size, matmul_dtype="float32" if dtype_name == "f32" else "bfloat16")
      update = jax.jit(agent.update)
      key = jax.random.PRNGKey(3)
      compiled = update.lower(state, tbatch, key).compile()
      text = compiled.as_text()
      jax.block_until_ready(compiled(state, tbatch, key))
      t = run.median_time(
          lambda: jax.block_until_ready(compiled(state, tbatch, key)), repeats)
      out[f"update_ms/{size}/{dtype_name}"] = 1e3 * t
      out[f"update_gflop/{size}/{dtype_name}"] = timing.compiled_flops(
          compiled) / 1e9
      for lib, marker in LIBRARY_MARKERS.items():
        out[f"library_dots/{size}/{dtype_name}/{lib}"] = text.count(marker)
      # The HLO without metadata (names of source lines) identifies the
      # program XLA built.
      body = "\n".join(line.split(", metadata=")[0]
                       for line in text.splitlines())
      out[f"hlo/{size}/{dtype_name}"] = hashlib.sha1(body.encode()).hexdigest()
  return out


def dot_forms(repeats: int, n: int = 1024) -> dict:
  """GFLOP/s of the three dot forms of a dense layer's update, n³ each, in
  f32 and bf16 (f32 accumulation), under the current ``XLA_FLAGS``: the
  forward x·W, the weight gradient xᵀ·g and the input gradient g·Wᵀ."""
  import jax
  import jax.numpy as jnp
  sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
  import run  # benchmarks/run.py: timing helpers
  keys = jax.random.split(jax.random.PRNGKey(0), 2)
  a, b = (jax.random.normal(k, (n, n)) for k in keys)
  # As networks.low_precision_dot_general and JAX's dot transpose emit them:
  # dot_general contracting (lhs dim, rhs dim), no transposes.
  dot = lambda lhs, rhs: lambda x, y: jax.lax.dot_general(
      x, y, (((lhs,), (rhs,)), ((), ())), preferred_element_type=jnp.float32)
  forms = {"x·W": dot(1, 0), "xᵀ·g (weight grad)": dot(0, 0),
           "g·Wᵀ (input grad)": dot(1, 1)}
  out = {}
  for dtype in (jnp.float32, jnp.bfloat16):
    x, y = a.astype(dtype), b.astype(dtype)
    for name, form in forms.items():
      f = jax.jit(form)
      text = f.lower(x, y).compile().as_text()
      jax.block_until_ready(f(x, y))
      t = run.median_time(lambda: jax.block_until_ready(f(x, y)), repeats)
      library = "ynn" if LIBRARY_MARKERS["ynn"] in text else "eigen"
      out[f"{jnp.dtype(dtype).name} {name}"] = (2.0 * n**3 / t / 1e9, library)
  return out


def run_option(name: str, repeats: int) -> dict:
  # XLA silently ignores a word of XLA_FLAGS without a leading "--".
  stray = [word for word in OPTIONS[name].split() if not word.startswith("--")]
  if stray:
    raise ValueError(f"option {name}: {stray} would be ignored by XLA; every "
                     "XLA_FLAGS word must start with --")
  env = dict(os.environ, XLA_FLAGS=OPTIONS[name])
  proc = subprocess.run(
      [sys.executable, os.path.abspath(__file__), "--child",
       "--repeats", str(repeats)], env=env, capture_output=True, text=True,
      check=False)
  if proc.returncode != 0:
    raise RuntimeError(f"option {name} ({OPTIONS[name]!r}) failed:\n"
                       f"{proc.stderr[-3000:]}")
  return json.loads(proc.stdout.strip().splitlines()[-1])


def summarise(samples: dict) -> dict:
  """Median over rounds of every number (hashes: the first round's)."""
  out = {}
  for name, rounds in samples.items():
    merged = {}
    for key in rounds[0]:
      values = [r[key] for r in rounds]
      merged[key] = (values[0] if isinstance(values[0], str)
                     else statistics.median(values))
    out[name] = merged
  return out


def print_table(results: dict):
  """One row per option × size × matmul dtype."""
  default = results["default"]
  print("\n| option | size | matmuls | floor GFLOP/s | update ms | "
        "× own f32 floor | × best f32 floor | dots to ynn/onednn/xnn | "
        "HLO = default |")
  print("|---|---|---|---|---|---|---|---|---|")
  for size in SIZES:
    best = max(r[f"floor_gflops/{size}/f32"] for r in results.values())
    for name, r in results.items():
      for dt in ("f32", "bf16"):
        gflop = r[f"update_gflop/{size}/{dt}"]
        ms = r[f"update_ms/{size}/{dt}"]
        own = ms / (gflop / r[f"floor_gflops/{size}/f32"] * 1e3)
        vs_best = ms / (gflop / best * 1e3)
        libs = "/".join(str(r[f"library_dots/{size}/{dt}/{lib}"])
                        for lib in LIBRARY_MARKERS)
        same = r[f"hlo/{size}/{dt}"] == default[f"hlo/{size}/{dt}"]
        print(f"| {name} | {size} | {dt} | "
              f"{r[f'floor_gflops/{size}/{dt}']:.0f} | {ms:.1f} | {own:.2f} | "
              f"{vs_best:.2f} | {libs} | {'yes' if same else 'no'} |")


def main(argv=None):
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--rounds", type=int, default=2)
  parser.add_argument("--repeats", type=int, default=5,
                      help="timed calls per measurement (median)")
  parser.add_argument("--options", default=",".join(OPTIONS),
                      help="comma-separated subset of " + ",".join(OPTIONS))
  parser.add_argument("--out", default="", help="write the JSON here")
  parser.add_argument("--dot_forms", action="store_true",
                      help="only time the forward, weight-gradient and "
                      "input-gradient dot forms under the current XLA_FLAGS")
  parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
  args = parser.parse_args(argv)
  if args.dot_forms:
    print("| dot (1024³) | GFLOP/s | run by |\n|---|---|---|")
    for name, (rate, library) in dot_forms(args.repeats).items():
      print(f"| {name} | {rate:.0f} | {library} |")
    return 0
  if args.child:
    print(json.dumps(_child(args.repeats)))
    return 0
  names = args.options.split(",")
  unknown = [n for n in names if n not in OPTIONS]
  if unknown:
    parser.error(f"unknown options {unknown}; valid: {', '.join(OPTIONS)}")
  if "default" not in names:
    names.insert(0, "default")
  samples = {name: [] for name in names}
  for r in range(args.rounds):
    for name in names:
      print(f"round {r + 1}/{args.rounds}: {name} ({OPTIONS[name] or 'no flags'})",
            flush=True)
      samples[name].append(run_option(name, args.repeats))
  results = summarise(samples)
  print_table(results)
  sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
  import run  # benchmarks/run.py, beside this script
  run.write_json(args.out, results)
  return 0


if __name__ == "__main__":
  sys.exit(main())

"""The import graph has no cycles: a module imports only what lies below it.

The graph is read from the source, every ``import`` statement counted,
those at module level and those inside functions (a lazy import hides a
cycle from Python, not from the design). Importing ``a.b.c`` also imports
the packages ``a.b`` on the way, unless the importer lives inside them.
"""

from __future__ import annotations

import ast
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _modules(package_dir: str) -> dict[str, str]:
  """Dotted name → path of every module under ``package_dir``."""
  base = os.path.dirname(package_dir)
  out = {}
  for folder, _, files in os.walk(package_dir):
    for name in files:
      if name.endswith(".py"):
        path = os.path.join(folder, name)
        parts = os.path.relpath(path, base)[:-3].split(os.sep)
        if parts[-1] == "__init__":
          parts = parts[:-1]
        out[".".join(parts)] = path
  return out


def _imported(node, module: str, is_package: bool,
              modules: dict[str, str]) -> list[str]:
  """The dotted names an import statement in ``module`` asks for: each
  ``from x import y`` is the module ``x.y`` if there is one, else ``x``."""
  if isinstance(node, ast.Import):
    return [a.name for a in node.names]
  base = node.module or ""
  if node.level:
    parts = module.split(".")
    if not is_package:
      parts = parts[:-1]
    parts = parts[:len(parts) - node.level + 1]
    base = ".".join(parts + ([base] if base else []))
  return [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base
          for a in node.names]


def import_graph(modules: dict[str, str]) -> dict[str, set[str]]:
  """Module → the modules (of ``modules``) it imports, anywhere in it."""
  graph = {m: set() for m in modules}
  for module, path in modules.items():
    with open(path, encoding="utf-8") as f:
      tree = ast.parse(f.read())
    package = path.endswith("__init__.py")
    for node in ast.walk(tree):
      if not isinstance(node, (ast.Import, ast.ImportFrom)):
        continue
      for name in _imported(node, module, package, modules):
        while name and name not in modules:
          name = name.rpartition(".")[0]
        target, first = name, True
        while target and target != module and "." in target:
          inside = (module + ".").startswith(target + ".")
          if first or not inside:  # a parent package on the way
            graph[module].add(target)
          first = False
          target = target.rpartition(".")[0]
  return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
  """The strongly connected components with more than one module."""
  index, low, stack, on_stack, found = {}, {}, [], set(), []

  def visit(v):
    index[v] = low[v] = len(index)
    stack.append(v)
    on_stack.add(v)
    for w in sorted(graph[v]):
      if w not in index:
        visit(w)
        low[v] = min(low[v], low[w])
      elif w in on_stack:
        low[v] = min(low[v], index[w])
    if low[v] == index[v]:
      component = []
      while True:
        w = stack.pop()
        on_stack.discard(w)
        component.append(w)
        if w == v:
          break
      if len(component) > 1:
        found.append(sorted(component))

  for v in sorted(graph):
    if v not in index:
      visit(v)
  return found


def _scripts(folder: str) -> dict[str, str]:
  """The scripts of a folder whose siblings import them by bare name."""
  return {name[:-3]: os.path.join(folder, name)
          for name in os.listdir(folder) if name.endswith(".py")}


def test_the_cycle_finder_finds_a_cycle_and_a_lazy_one(tmp_path):
  package = tmp_path / "pkg"
  (package / "sub").mkdir(parents=True)
  (package / "__init__.py").write_text("")
  (package / "a.py").write_text("from pkg import b\n")
  (package / "b.py").write_text("def f():\n  from pkg import a\n")
  (package / "c.py").write_text("from pkg.sub import d\n")
  (package / "sub" / "__init__.py").write_text("from pkg.sub import e\n")
  (package / "sub" / "d.py").write_text("")
  (package / "sub" / "e.py").write_text("from pkg import c\n")
  (package / "sub" / "f.py").write_text("from pkg.sub import d\n")
  found = cycles(import_graph(_modules(str(package))))
  # a ↔ b through a function's import; c → sub (its __init__) → e → c.
  assert found == [["pkg.a", "pkg.b"], ["pkg.c", "pkg.sub", "pkg.sub.e"]]


def test_mrn_jax_has_no_import_cycle():
  graph = import_graph(_modules(os.path.join(ROOT, "mrn_jax")))
  assert len(graph) > 70 and graph["mrn_jax.train"]  # the whole package
  assert cycles(graph) == []


FAMILIES = ("mrn_jax.offpolicy", "mrn_jax.ppo")
TOP = ("mrn_jax.train", "mrn_jax.runner")  # the entry and its host loop
TRAINERS = ("mrn_jax.offpolicy", "mrn_jax.ppo.trainer", "mrn_jax.ppo.prefppo")


def _family(module: str) -> str | None:
  return next((f for f in FAMILIES
               if module == f or module.startswith(f + ".")), None)


def test_only_the_entry_imports_a_family():
  """A family imports neither the entry, the host loop nor the other
  family; below them nothing imports a family's trainer (``ppo.config``,
  the PPO fields' checks that ``config.py`` runs, is not one)."""
  graph = import_graph(_modules(os.path.join(ROOT, "mrn_jax")))
  assert graph["mrn_jax.train"] >= {"mrn_jax.offpolicy.trainer",
                                    "mrn_jax.ppo.trainer"}
  for module, imported in sorted(graph.items()):
    own = _family(module)
    if own is not None:
      bad = [i for i in imported if i in TOP or _family(i) not in (None, own)]
    elif module not in TOP:
      bad = [i for i in imported if i in TOP or i.startswith(TRAINERS)]
    else:
      continue
    assert bad == [], (module, bad)


def test_benchmark_scripts_have_no_import_cycle():
  folder = os.path.join(ROOT, "benchmarks")
  scripts = _scripts(folder)
  graph = {name: set() for name in scripts}
  for name, path in scripts.items():
    with open(path, encoding="utf-8") as f:
      tree = ast.parse(f.read())
    for node in ast.walk(tree):
      if isinstance(node, ast.Import):
        graph[name].update(a.name for a in node.names if a.name in scripts)
  assert graph["run"] >= {"train_speed"}  # the scripts' imports were read
  assert cycles(graph) == []


# Where an algorithm's row may be read: the table itself, the entries (the
# library's and the CLI's) and the families' trainer constructors, which
# hand the row's flags on as arguments.
ROW_READERS = {"mrn_jax/config.py": None, "mrn_jax/train.py": None,
               "experiments/train.py": None,
               "mrn_jax/offpolicy/trainer.py": "__init__",
               "mrn_jax/ppo/trainer.py": "__init__"}


def row_reads(path: str) -> list[tuple[int, str]]:
  """``(line, function)`` of each read of an algorithm's row in a file: a
  call of ``algorithm(...)`` or a use of ``ALGORITHMS``."""
  with open(path, encoding="utf-8") as f:
    tree = ast.parse(f.read())
  found = []

  def visit(node, function):
    if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
      function = node.name
    called = isinstance(node, ast.Call) and (
        getattr(node.func, "attr", None) == "algorithm" or
        getattr(node.func, "id", None) == "algorithm")
    named = (getattr(node, "id", None) == "ALGORITHMS" or
             getattr(node, "attr", None) == "ALGORITHMS" or
             (isinstance(node, ast.alias) and node.name == "ALGORITHMS"))
    if called or named:
      found.append((getattr(node, "lineno", 0), function))
    for child in ast.iter_child_nodes(node):
      visit(child, function)

  visit(tree, None)
  return found


def test_row_reads_are_found(tmp_path):
  path = tmp_path / "m.py"
  path.write_text("from mrn_jax.config import ALGORITHMS\n"
                  "def f(c):\n  return config_lib.algorithm(c).meta\n")
  assert row_reads(str(path)) == [(1, None), (3, "f")]


def test_only_the_table_the_entries_and_the_builders_read_a_row():
  reads = {}
  for folder in ("mrn_jax", "experiments", "benchmarks"):
    for base, _, files in os.walk(os.path.join(ROOT, folder)):
      for name in files:
        if name.endswith(".py"):
          path = os.path.join(base, name)
          rel = os.path.relpath(path, ROOT)
          allowed = ROW_READERS.get(rel, "")
          bad = [(line, fn) for line, fn in row_reads(path)
                 if not (rel in ROW_READERS and allowed in (None, fn))]
          if bad:
            reads[rel] = bad
  assert reads == {}
  assert row_reads(os.path.join(ROOT, "mrn_jax/ppo/trainer.py"))  # read here

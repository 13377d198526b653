"""Makes ``metaworld.envs.mujoco`` importable from this folder.

metaworld 3.1.1 has ``metaworld.envs`` but no ``metaworld.envs.mujoco``; the
official ``utils.py`` imports ``metaworld.envs.mujoco.env_dict``. Python runs
this module at start-up when this folder is on PYTHONPATH (the harness puts
it there). It appends a finder to ``sys.meta_path`` that serves exactly the
two names below from ``_metaworld_mujoco/`` and nothing else: every other
``metaworld`` module is the real package's, and being last, the finder never
shadows a real ``metaworld.envs.mujoco`` where one exists.
"""

import importlib.abc
import importlib.util
import os
import sys

_HERE = os.path.join(os.path.dirname(os.path.abspath(__file__)),
                     "_metaworld_mujoco")
_SERVED = {
    "metaworld.envs.mujoco": os.path.join(_HERE, "__init__.py"),
    "metaworld.envs.mujoco.env_dict": os.path.join(_HERE, "env_dict.py"),
}


class _MetaworldMujocoFinder(importlib.abc.MetaPathFinder):

  def find_spec(self, fullname, path=None, target=None):
    del path, target
    if fullname not in _SERVED:
      return None
    package = fullname == "metaworld.envs.mujoco"
    return importlib.util.spec_from_file_location(
        fullname, _SERVED[fullname],
        submodule_search_locations=[_HERE] if package else None)


if not any(isinstance(f, _MetaworldMujocoFinder) for f in sys.meta_path):
  sys.meta_path.append(_MetaworldMujocoFinder())

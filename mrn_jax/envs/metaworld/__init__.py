"""Meta-world Sawyer tasks on MJX (own MJCF, Meta-world's v2 rewards).

Registered names (family ``"metaworld"``; aliases ``<name>-v2``/``-v3``):
``button-press``, ``drawer-open``, ``window-open``. Build them with
``mrn_jax.envs.make(name, num_envs=N)``. The base class and the MJCF builder
for further tasks are :mod:`.base` and :mod:`.scene`.
"""

from mrn_jax.envs import registry
from mrn_jax.envs.metaworld import base
from mrn_jax.envs.metaworld.base import SawyerEnv
from mrn_jax.envs.metaworld.button_press import ButtonPress
from mrn_jax.envs.metaworld.drawer_open import DrawerOpen
from mrn_jax.envs.metaworld.window_open import WindowOpen

TASKS = {
    "button-press": ButtonPress,
    "drawer-open": DrawerOpen,
    "window-open": WindowOpen,
}


def register_task(name: str, env_class, default_config=base.default_config):
  """Registers a Sawyer task under ``name`` with ``-v2``/``-v3`` aliases."""
  registry.register(name, env_class, default_config, family="metaworld",
                    aliases=(f"{name}-v2", f"{name}-v3"))


for _name, _cls in TASKS.items():
  register_task(_name, _cls)

__all__ = ["SawyerEnv", "ButtonPress", "DrawerOpen", "WindowOpen", "TASKS",
           "register_task"]
from mrn_jax.envs.metaworld import door_open  # registers door-open
from mrn_jax.envs.metaworld import sweep_into  # registers sweep-into
from mrn_jax.envs.metaworld import hammer  # registers hammer

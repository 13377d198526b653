"""Meta-world Sawyer tasks on MJX (own MJCF, Meta-world's v2 rewards).

Registered names (family ``"metaworld"``; aliases ``<name>-v2``/``-v3``):
``button-press``, ``drawer-open``, ``window-open``, ``door-open``,
``sweep-into``, ``hammer``. Build them with
``mrn_jax.envs.make(name, num_envs=N)``. The base class and the MJCF builder
for further tasks are :mod:`.base` and :mod:`.scene`.
"""

from mrn_jax.envs import registry
from mrn_jax.envs.metaworld import base
from mrn_jax.envs.metaworld.base import SawyerEnv
from mrn_jax.envs.metaworld.button_press import ButtonPress
from mrn_jax.envs.metaworld.door_open import DoorOpen
from mrn_jax.envs.metaworld.drawer_open import DrawerOpen
from mrn_jax.envs.metaworld.hammer import Hammer
from mrn_jax.envs.metaworld.sweep_into import SweepInto
from mrn_jax.envs.metaworld.window_open import WindowOpen

TASKS = {
    "button-press": ButtonPress,
    "drawer-open": DrawerOpen,
    "window-open": WindowOpen,
    "door-open": DoorOpen,
    "sweep-into": SweepInto,
    "hammer": Hammer,
}


def register_task(name: str, env_class, default_config=base.default_config):
  """Registers a Sawyer task under ``name`` with ``-v2``/``-v3`` aliases."""
  registry.register(name, env_class, default_config, family="metaworld",
                    aliases=(f"{name}-v2", f"{name}-v3"))


for _name, _cls in TASKS.items():
  register_task(_name, _cls)

__all__ = ["SawyerEnv", "ButtonPress", "DrawerOpen", "WindowOpen", "DoorOpen",
           "SweepInto", "Hammer", "TASKS", "register_task"]

"""Served as ``metaworld.envs.mujoco`` (see ``sitecustomize``): a package
whose only module is ``env_dict``."""

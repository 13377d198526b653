"""The SAC family: SAC with the true reward, PEBBLE, SURF, RUNE, MRN and RIME.

Modules::

    from mrn_jax.offpolicy import trainer        # trainer.Trainer(config), TrainState
    from mrn_jax.offpolicy import reward_hooks   # PEBBLE/SURF/RUNE/MRN/RIME on SAC

Build a trainer with :func:`mrn_jax.train.make_trainer`, which validates the
config first.
"""

"""Control schemes of the Active Seat and the physical models they run on.

``schemes.models``: the physics (trunk, bladder, filters, haptic, policies);
``schemes.world_models.compute_models``: every model on both worlds;
``schemes.registry.SCHEMES``: the schemes by id; ``schemes.evaluation``: the common ground.
Nothing here reads or writes files.
"""

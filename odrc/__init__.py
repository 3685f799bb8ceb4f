"""odrc: optimal disturbance rejection heading control of an AUV, in a MuJoCo testbed.

Rooms and their doors:

* ``odrc.model``, ``odrc.waves``, ``odrc.current``: the physics models (pure functions).
* ``odrc.design``, ``odrc.approx``: controller design and successive approximation (pure).
* ``odrc.plant``: the MuJoCo hull and its hydrodynamics callback (state lives here).
* ``odrc.controllers``, ``odrc.runner``, ``odrc.metrics``, ``odrc.plots``: the runtime loop.
* ``hil``: the MAVLink bridge; the plant never imports it.

``odrc.simulate(scenario, controller)`` runs a scenario from Python (:mod:`odrc.api`).
"""

__version__ = "0.1.0"

__all__ = ["Simulation", "simulate", "__version__"]


def __getattr__(name: str):
    # odrc.simulate loads the plant (MuJoCo) only when called for: `import odrc.model` stays pure
    if name in ("simulate", "Simulation"):
        from . import api

        return getattr(api, name)
    raise AttributeError(f"module 'odrc' has no attribute {name!r}")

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

#: The Gymnasium id of the heading-control environment (:mod:`odrc.gym_env`).
GYM_ENV_ID = "odrc/HeadingControl-v0"


def _register_gym_env() -> None:
    """Register :data:`GYM_ENV_ID` with Gymnasium, if it is installed, so that ``import odrc``
    then ``gymnasium.make("odrc/HeadingControl-v0")`` works (Gymnasium 1.x discovers no
    plug-ins).  The entry point is a string: :mod:`odrc.gym_env`, the plant and MuJoCo load
    only when the environment is made."""
    import importlib.util

    try:
        if importlib.util.find_spec("gymnasium") is None:
            return
        import gymnasium

        if GYM_ENV_ID not in gymnasium.registry:
            gymnasium.register(id=GYM_ENV_ID, entry_point="odrc.gym_env:HeadingControlEnv")
    except Exception:  # noqa: BLE001 - a broken optional extra must not stop odrc
        return


_register_gym_env()


def __getattr__(name: str):
    # odrc.simulate loads the plant (MuJoCo) only when called for: `import odrc.model` stays pure
    if name in ("simulate", "Simulation"):
        from . import api

        return getattr(api, name)
    raise AttributeError(f"module 'odrc' has no attribute {name!r}")

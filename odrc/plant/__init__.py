"""The MuJoCo plant: hull on a free joint, rudder servo, exact sway-yaw hydrodynamics, waves, current.

Public API
----------
``PlantConfig``, ``WaveConfig``             configuration (odrc.current.CurrentConfig for the current)
``Plant(config)``                           context manager; ``step(rudder_cmd_rad, n_steps=1)``,
                                            ``measurement() -> Measurement``, ``wave_state()``,
                                            ``encounter_frequencies()``, ``wave_phases()``,
                                            ``time``, ``dt``, ``model``, ``data``
``Measurement``                             frozen, NED/FRD (see its docstring)
``reference_trajectory(config, t_grid, rudder_of_t)``  pure solve_ivp reference (no MuJoCo)
``mjcf_path()``, ``load_model(config)``     the MJCF and the configured MjModel (a copy of
                                            the hull compiled once per process)
``PlantBusyError``                          a plant used outside its ``with`` block or entered
                                            twice; more compiled plants than the table holds
``odrc.plant.kernel``                       the physics and the per-step work, written once for
                                            the Python and the compiled (numba) callback

Any number of plants can be active in one process, stepped interleaved or from threads of
their own (one thread per plant): MuJoCo's global control callback dispatches to the plant
that owns the MjData it is called for (:mod:`odrc.plant.hydro`, :mod:`odrc.plant.fastpath`).

Frames: MuJoCo world NWU (x north, y west, z up), body FLU; NED heading psi = -MuJoCo yaw,
positive to starboard.  See ``mjcf/auv.xml`` and :mod:`odrc.plant.hydro`.

The names that need MuJoCo are imported lazily, so ``odrc.plant.config`` and
``odrc.plant.reference_integrator`` work without it.
"""

from __future__ import annotations

from .config import ENCOUNTERS, INTEGRATORS, PlantConfig, WaveConfig
from .reference_integrator import ReferenceResult, reference_trajectory

_LAZY = {"Measurement": "plant", "Plant": "plant", "load_model": "plant", "mjcf_path": "plant",
         "wrap_angle": "plant", "PlantBusyError": "hydro"}

__all__ = ["ENCOUNTERS", "INTEGRATORS", "PlantConfig", "ReferenceResult", "WaveConfig",
           "reference_trajectory", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

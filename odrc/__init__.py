"""odrc: optimal disturbance rejection heading control of an AUV, in a MuJoCo testbed.

Rooms and their doors:

* ``odrc.model``, ``odrc.waves``, ``odrc.current``: the physics models (pure functions).
* ``odrc.design``, ``odrc.approx``: controller design and successive approximation (pure).
* ``odrc.plant``: the MuJoCo hull and its hydrodynamics callback (state lives here).
* ``odrc.controllers``, ``odrc.runner``, ``odrc.metrics``, ``odrc.plots``: the runtime loop.
* ``hil``: the MAVLink bridge; the plant never imports it.
"""

__version__ = "0.1.0"

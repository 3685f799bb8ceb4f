"""``odrc view``: MuJoCo's passive viewer on a scenario running in (about) real time."""

from __future__ import annotations

import time

from .scenario import Scenario


def view_scenario(sc: Scenario, *, controller: str | None = None, duration_s: float | None = None) -> int:
    """Run the scenario's closed loop and show it in ``mujoco.viewer`` until the window closes."""
    import mujoco.viewer

    from .plant import Plant
    from .runner import ControllerSource, prepare_run

    setup = prepare_run(sc, duration_s=duration_s)
    source = ControllerSource(controller or sc.sections["run"]["controller"])
    with Plant(setup.plant) as plant:
        cadence = source.prepare(plant, setup)      # the controller exactly as `odrc run` builds it
        with mujoco.viewer.launch_passive(plant.model, plant.data) as viewer:
            start = time.monotonic()
            k = 0
            while viewer.is_running() and plant.time < setup.duration_s:
                plant.step(source.exchange(plant.measurement(), k, False), cadence.steps_per_exchange)
                k += 1
                viewer.sync()
                lag = plant.time - (time.monotonic() - start)
                if lag > 0:
                    time.sleep(lag)
    return 0

"""``odrc view``: MuJoCo's passive viewer on a scenario running in (about) real time."""

from __future__ import annotations

import time

from .scenario import Scenario


def view_scenario(sc: Scenario, *, controller: str | None = None, duration_s: float | None = None) -> int:
    """Run the scenario's closed loop and show it in ``mujoco.viewer`` until the window closes."""
    import mujoco.viewer

    from .scenario_objects import exosystem_state_of
    from .controllers import make_controller
    from .plant import Plant
    from .runner import prepare_run

    name = controller or sc.sections["run"]["controller"]
    setup = prepare_run(sc, duration_s=duration_s)
    duration, sea, design, pcfg, control_dt = (setup.duration_s, setup.sea, setup.design, setup.plant,
                                               setup.control_dt_s)
    n_sub = int(round(control_dt / pcfg.physics_dt_s))
    reference = setup.reference
    with Plant(pcfg) as plant:
        ctrl = make_controller(name, design, dt=control_dt, reference=reference,
                               wave_state=exosystem_state_of(plant, sea),
                               rudder_limit_rad=pcfg.rudder_limit_rad)
        with mujoco.viewer.launch_passive(plant.model, plant.data) as viewer:
            start = time.monotonic()
            while viewer.is_running() and plant.time < duration:
                meas = plant.measurement()
                plant.step(ctrl.update(meas.t, meas), n_sub)
                viewer.sync()
                lag = plant.time - (time.monotonic() - start)
                if lag > 0:
                    time.sleep(lag)
    return 0

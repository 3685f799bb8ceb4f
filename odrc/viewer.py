"""``odrc view``: MuJoCo's passive viewer on a scenario running in (about) real time."""

from __future__ import annotations

import time

from .scenario import Scenario


def view_scenario(sc: Scenario, *, controller: str | None = None, duration_s: float | None = None) -> int:
    """Run the scenario's closed loop and show it in ``mujoco.viewer`` until the window closes."""
    import mujoco.viewer

    from .build import build_design, build_plant_config, build_sea, exosystem_state_of
    from .controllers import make_controller
    from .controllers.reference import HeadingReference
    from .plant import Plant
    from .runner import heading_reference

    name = controller or sc.sections["run"]["controller"]
    duration = duration_s or sc.sections["run"]["duration_s"]
    sea = build_sea(sc)
    design = build_design(sc, sea=sea)
    pcfg = build_plant_config(sc, sea=sea)
    control_dt = sc.sections["plant"]["control_dt_s"]
    n_sub = int(round(control_dt / pcfg.physics_dt_s))
    reference = HeadingReference(heading_reference(sc))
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

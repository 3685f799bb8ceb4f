"""A closed-loop run of the plant logged for comparison with a reference integration (test helper).

Shared by tests/test_plant_validation.py (planar) and tests/test_plant_6dof.py (6 DOF).
"""

import numpy as np

from odrc.plant import Plant


def fly_logged(cfg, logic, t_end: float, sample, per_control: int = 10, at_end=None):
    """Run ``cfg`` with ``logic(measurement)`` commanded every ``per_control`` physics steps.

    ``sample(measurement)`` gives the values logged at each command (a dict); the actual
    rudder angle is kept at every physics step.  Returns ``(log, t_fine, rudder_fine, end)``:
    the samples as arrays, the physics-step times and rudder angles, and ``at_end(plant)``
    (None without it), evaluated before the plant closes.
    """
    rows, t_fine, rudder_fine = [], [0.0], [0.0]
    with Plant(cfg) as plant:
        iq = plant.model.jnt_qposadr[plant.model.joint("rudder").id]
        qpos = plant.data.qpos
        rudder_fine[0] = float(qpos[iq])
        for _ in range(int(round(t_end / (plant.dt * per_control))) + 1):
            m = plant.measurement()
            rows.append(sample(m))
            if m.t >= t_end - 1e-9:
                break
            cmd = logic(m)
            for _ in range(per_control):
                plant.step(cmd)
                t_fine.append(plant.time)
                rudder_fine.append(float(qpos[iq]))
        end = at_end(plant) if at_end is not None else None
    log = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    return log, np.array(t_fine), np.array(rudder_fine), end

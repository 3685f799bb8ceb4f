"""The per-run function of a sweep, the same for every backend, and the columns of its row.

Every metric of the run's ``metrics.json`` lands in the row: the known ones in columns of
their own (SI units, radians, as in ``metrics.json``), any other in the ``extra`` column as a
JSON object.  A run that raises is a row too, with status ``error`` and the exception in
``message``, so one broken point does not stop a sweep.
"""

from __future__ import annotations

import json
import math
import tempfile
import time
from typing import Any, Callable, Mapping

from ..metrics import TRACKING_KEYS
from .grid import RunSpec, wrap_deg

PARAM_COLUMNS: tuple[str, ...] = ("run_id", "scenario", "controller", "hs_m", "wave_dir_deg", "current_m_s",
                                  "current_dir_deg", "seed", "duration_s")
METRIC_COLUMNS: tuple[str, ...] = TRACKING_KEYS + (
    "status", "message", "sim_s", "steps", "rows", "control_dt_s", "physics_dt_s", "wall_s", "rtf",
    "controller_replans", "controller_safeguard_events", "controller_wall_s_mean")
#: Every column of the CSV, in order.
COLUMNS: tuple[str, ...] = PARAM_COLUMNS + METRIC_COLUMNS + ("extra",)
#: Columns that depend on the machine's speed: left out when rows are compared.
TIMING_COLUMNS: tuple[str, ...] = ("wall_s", "rtf", "controller_wall_s_mean")
#: Statuses of a finished run (a row ``--resume`` keeps); ``interrupted`` rows are never written.
FINAL_STATUSES: tuple[str, ...] = ("completed", "diverged", "error")
#: Keys of metrics.json that repeat a parameter column.
_SAME_AS_PARAMS = ("scenario", "controller", "seed")


def scenario_for(spec: RunSpec, base):
    """The base scenario with the point's wave height, directions and current filled in."""
    from ..scenario_objects import nominal_heading_rad

    heading = math.degrees(nominal_heading_rad(base))
    return base.with_overrides({
        "wave": {"significant_height_m": spec.hs_m, "direction_deg": wrap_deg(heading + spec.wave_dir_deg)},
        "current": {"speed_m_s": spec.current_m_s, "direction_deg": wrap_deg(heading + spec.current_dir_deg)},
    })


def metrics_row(spec: RunSpec, metrics: dict[str, Any]) -> dict[str, Any]:
    """One CSV row (a dict over :data:`COLUMNS`) from a run's metrics."""
    row = dict.fromkeys(COLUMNS)
    row.update(spec.params())
    extra = {}
    for k, v in metrics.items():
        if k in METRIC_COLUMNS:
            row[k] = v
        elif k not in _SAME_AS_PARAMS:
            extra[k] = v
    row["extra"] = json.dumps(extra, sort_keys=True) if extra else ""
    return row


def run_point(spec: RunSpec, base, runners: Mapping[str, Callable[..., Any]] | None = None) -> dict[str, Any]:
    """Run one point of a sweep headless (no files kept) and return its CSV row.

    ``base`` is the loaded base :class:`~odrc.scenario.Scenario`; ``runners`` the external
    pilots by name (``run_case`` of :class:`odrc.cli_common.PeerPilot`; each call starts its
    own firmware instance on ports of its own, so parallel workers share nothing).  Deterministic: the same
    spec gives the same row, bit for bit, on one machine, whichever process runs it (only
    :data:`TIMING_COLUMNS` differ).
    """
    from ..regress.runs import run_one, scalar_metrics

    t0 = time.monotonic()
    try:
        sc = scenario_for(spec, base)
        with tempfile.TemporaryDirectory(prefix="odrc-sweep-") as tmp:
            res = run_one(sc, spec.controller, (runners or {}).get(spec.controller), duration_s=spec.duration_s,
                          seed=spec.seed, out_dir=tmp)
        return metrics_row(spec, scalar_metrics(res.metrics))
    except Exception as exc:  # noqa: BLE001 - a failed point is a row, the sweep goes on
        return metrics_row(spec, {"status": "error", "message": f"{type(exc).__name__}: {exc}",
                                  "wall_s": time.monotonic() - t0})

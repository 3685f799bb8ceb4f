"""``odrc compare``: the same scenarios under several controllers, side by side.

Each (scenario, controller) pair is one :func:`odrc.runner.run_scenario` with the same seed,
so the sea and the current are identical across controllers.  The table is printed as plain
text or Markdown (``--markdown``) and the runs are kept under ``--out``.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from .controllers.registry import file_stem
from .errors import ConfigError
from .scenario import Scenario, load_scenario

#: Columns of the table: metric key, header, scale to the displayed unit.
COLUMNS = (("rms_psi_e", "rms psi_e (deg)", 180 / math.pi), ("max_abs_psi_e", "max abs psi_e (deg)", 180 / math.pi),
           ("rms_rudder", "rms rudder (deg)", 180 / math.pi), ("saturated_fraction", "saturated (%)", 100.0),
           ("J", "J (16)", 1.0))


def compare(scenarios: Sequence[Any], controllers: Sequence[str], *, duration_s: float | None, seed: int,
            out_dir: str | Path | None = None,
            runners: Mapping[str, Callable[..., Any]] | None = None) -> list[dict]:
    """Run every scenario under every controller; returns one dict of metrics per run.

    ``runners`` run the external pilots among ``controllers`` (``{name: run_case}`` of
    :func:`odrc.cli_common.case_runners`, given by the command line); the others are in-process.
    An external pilot's heading metrics leave out its start-up (run before t = 0), so they
    compare with the in-process rows.
    """
    from .regress.runs import run_one
    if not scenarios or not controllers:
        raise ConfigError("compare: expected at least one scenario and one controller")
    base = Path(out_dir) if out_dir else Path(tempfile.mkdtemp(prefix="odrc-compare-"))
    rows = []
    for name in scenarios:
        sc = name if isinstance(name, Scenario) else load_scenario(name)
        for ctrl in controllers:
            res = run_one(sc, ctrl, (runners or {}).get(ctrl), duration_s=duration_s, seed=seed,
                          out_dir=base / f"{sc.name}-{file_stem(ctrl)}")
            rows.append({"scenario": sc.name, "controller": ctrl, "status": res.status, **res.metrics})
    return rows


def format_table(rows: list[dict], markdown: bool = False) -> str:
    """The comparison as a text or Markdown table (degrees and percent at this edge)."""
    head = ["scenario", "controller"] + [h for _, h, _ in COLUMNS]
    body = []
    for r in rows:
        cells = [r["scenario"], r["controller"]]
        for key, _, scale in COLUMNS:
            v = r.get(key)
            cells.append("n/a" if v is None else f"{v * scale:.3f}" if key == "J" else f"{v * scale:.2f}")
        if r["status"] != "completed":
            cells[1] += f" ({r['status']})"
        body.append(cells)
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(c) + " |" for c in body]
        return "\n".join(lines)
    widths = [max(len(str(x)) for x in col) for col in zip(head, *body)]
    fmt = "  ".join(f"{{:<{w}}}" if i < 2 else f"{{:>{w}}}" for i, w in enumerate(widths))
    return "\n".join(fmt.format(*row) for row in [head] + body)

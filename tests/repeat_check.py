"""Two runs compared for repeatability: ``log.csv`` byte for byte, ``metrics.json`` entry by
entry but for named fields (each with why it may differ).  Shared by the firmwares' repeat tests."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Mapping

from odrc.cli import main


def flatten(obj, prefix: str = "") -> dict:
    """``{dotted path: value}`` of a JSON object (lists kept whole)."""
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            out.update(flatten(v, f"{prefix}{k}."))
        return out
    return {prefix[:-1]: obj}


def one_run(out: Path, controller: str, scenario: str, seed: int, duration_s: float | None) -> tuple[bytes, dict]:
    """``odrc run`` of ``controller`` on ``scenario``: (log.csv's bytes, flattened metrics.json)."""
    args = ["run", "--scenario", scenario, "--controller", controller, "--seed", str(seed), "--out", str(out),
            "--no-plots", "--quiet"]
    if duration_s is not None:
        args += ["--duration", f"{duration_s:g}"]
    assert main(args) == 0
    return (out / "log.csv").read_bytes(), flatten(json.loads((out / "metrics.json").read_text()))


def first_difference(a: bytes, b: bytes) -> str:
    """Where two logs first differ: the line and the columns that do."""
    la, lb = a.decode().splitlines(), b.decode().splitlines()
    for i, (x, y) in enumerate(zip(la, lb)):
        if x != y:
            cols = la[0].split(",")
            d = [f"{c}: {u} != {v}" for c, u, v in zip(cols, x.split(","), y.split(",")) if u != v]
            return f"line {i + 1}: " + "; ".join(d[:8])
    return f"{len(la)} lines against {len(lb)}"


def assert_same_run(a: tuple[bytes, dict], b: tuple[bytes, dict], excluded: Mapping[str, str]) -> None:
    """The two runs are one: every excluded field exists (a renamed one would leave the
    comparison silently), the logs are equal to the byte, every other metric is equal."""
    (log_a, m_a), (log_b, m_b) = a, b
    missing = sorted(k for k in excluded if k not in m_a)
    assert not missing, f"excluded fields not in metrics.json: {missing}"
    assert log_a == log_b, "log.csv differs: " + first_difference(log_a, log_b)
    assert set(m_a) == set(m_b)
    differ = {k: (m_a[k], m_b[k]) for k in m_a if k not in excluded and m_a[k] != m_b[k]}
    assert not differ, differ

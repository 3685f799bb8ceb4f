"""Repeatability of PX4 SITL runs: the same binary, scenario and seed, N times.

Runs ``odrc run --scenario S --controller px4 --seed SEED`` (ULog as ``odrc run``: on, unless
``--ulog off``) ``--runs`` times per scenario and prints, per run, J, the rms and max heading
error, and whether ``log.csv`` is identical to the first run's; then the spread of each metric
((max - min) / mean).  Needs ``ODRC_PX4_DIR``.

    python bench/px4_repeat.py [--scenarios heading-steps,moderate] [--runs 5] [--seed 1]
                               [--duration S] [--ulog on|off] [--keep DIR]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import tempfile
import time
from pathlib import Path



def log_digest(path: Path) -> str:
    """sha256 of ``log.csv`` (every column: the log has no wall-clock column)."""
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default="heading-steps,moderate")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--ulog", choices=("on", "off"), default="on")
    ap.add_argument("--keep", default=None, help="keep the run folders here")
    args = ap.parse_args()
    if not os.environ.get("ODRC_PX4_DIR"):
        raise SystemExit("ODRC_PX4_DIR is not set: PX4's SITL build folder (bin/px4 and etc/)")
    from hil.px4_source import run_px4
    from odrc.scenario import load_scenario

    tmp = tempfile.TemporaryDirectory()
    base = Path(args.keep) if args.keep else Path(tmp.name)
    summary = {}
    for name in args.scenarios.split(","):
        sc = load_scenario(name)
        rows = []
        for i in range(args.runs):
            out = base / f"{name}-{i}"
            t0 = time.monotonic()
            r = run_px4(sc, duration_s=args.duration, out_dir=out, seed=args.seed, plots=False, progress=False,
                        ulog=args.ulog == "on")
            m = r.metrics
            rows.append({"status": r.status, "J": m["J"], "rms_deg": m["rms_psi_e"] * 57.29577951308232,
                         "max_deg": m["max_abs_psi_e"] * 57.29577951308232, "rtf": m["rtf"],
                         "startup_s": m.get("startup_s"), "log": log_digest(out / "log.csv"),
                         "lockstep_faults": m.get("lockstep_faults"), "wall": time.monotonic() - t0})
            r0 = rows[-1]
            print(f"{name} run {i}: {r0['status']} J {r0['J']:.6f} rms {r0['rms_deg']:.5f} deg max "
                  f"{r0['max_deg']:.5f} deg start-up {r0['startup_s']:.3f} s x{r0['rtf']:.1f} faults "
                  f"{r0['lockstep_faults']} log {r0['log']}", flush=True)
        spread = {}
        for key in ("J", "rms_deg", "max_deg"):
            v = [r[key] for r in rows]
            spread[key] = (max(v) - min(v)) / statistics.mean(v) if statistics.mean(v) else 0.0
        same = sum(r["log"] == rows[0]["log"] for r in rows)
        print(f"{name}: {args.runs} runs, seed {args.seed}: J {min(r['J'] for r in rows):.4f}..{max(r['J'] for r in rows):.4f} "
              f"(spread {100 * spread['J']:.3f} %), rms spread {100 * spread['rms_deg']:.3f} %, max spread "
              f"{100 * spread['max_deg']:.3f} %; log.csv identical to run 0: {same}/{args.runs}", flush=True)
        summary[name] = {"runs": rows, "spread": spread, "identical_logs": same}
    print(json.dumps({k: {"spread": v["spread"], "identical_logs": v["identical_logs"]} for k, v in summary.items()}))
    tmp.cleanup()


if __name__ == "__main__":
    main()

"""A firmware in the loop: the one shape of PX4 SITL, ArduPilot Rover SITL and our own autopilot.

:class:`FirmwareSource` is a :class:`odrc.run_loop.RudderSource` made of three parts:

* ``link``: the simulator protocol, itself a rudder source (:class:`hil.bridge.HilBridge` for
  PX4's simulator protocol, :class:`hil.ardupilot_source.ArduPilotJsonSource` for ArduPilot's
  JSON backend);
* ``firmware``: the child process (a :class:`hil.child_process.FirmwareProcess`: ``Px4Sitl``,
  ``ArduRover``, :class:`hil.autopilot_source.AutopilotProcess`), made by :meth:`make_firmware`;
* a ground-station client (PX4's Offboard client, ArduPilot's GUIDED client; none for our
  autopilot), which each subclass adds with its exchange.

What it owns, written once: the life of the child (``start``: CPU pinning, then the child,
then the link waits for it; ``finish``: the child stopped, how it ended written into the
metrics before the loop writes them), the warm-up before t = 0 (:meth:`FirmwareSource.warmup`:
step the plant in lockstep until the firmware steers), why the firmware died
(:meth:`FirmwareSource.gone`), the metrics' shape and the one definition of
``lockstep_faults`` (:func:`lockstep_faults`).

``lockstep_faults``: the number of times the firmware and the plant did not step together or a
command from the firmware was lost: a wait that timed out, a gap in the answers, the peer
lost or restarted, a failsafe entered, a malformed command dropped, and the source's own waits
for the firmware that timed out (PX4's clock window, its settles and its barriers).  Statistics of a healthy lockstep are not
faults (PX4's ``stale_actuators``, ``steps_without_answer``; ArduPilot's ``stale_repeats``),
nor are link events the lockstep does not depend on (another sender address,
``peer_changes``; a failed send, ``send_errors``, which ArduPilot's resent frame,
``repeated_frames``, counts when it matters; unknown or unexpected messages).  The counters of
each link: :data:`LOCKSTEP_FAULTS`.
"""

from __future__ import annotations

import contextlib
import sys
from pathlib import Path
from typing import Any, Callable, TextIO

from odrc.errors import check_range

from .child_process import FirmwareProcess
from .link import LinkClosed
from .placement import shared_cpu

#: The counters of each simulator link that are lockstep faults (module docstring), by the
#: link's ``faults`` entry in ``metrics.json``: PX4's simulator protocol (the bridge) and
#: ArduPilot's JSON backend.
LOCKSTEP_FAULTS: dict[str, tuple[str, ...]] = {
    # a strict wait that timed out, a gap in the answers, a lost connection, a failsafe, a
    # malformed actuator message
    "px4-sim": ("lockstep_timeouts", "answer_gaps", "disconnects", "failsafe_entries", "nonfinite_actuator",
                "out_of_range_actuator"),
    # a frame resent (our answer lost), frames skipped, a restarted ArduPilot, a malformed
    # servo packet
    "ardupilot-json": ("repeated_frames", "skipped_frames", "peer_restarts", "bad_length", "bad_magic",
                       "bad_frame_rate", "pwm_out_of_range"),
}


def lockstep_faults(link: str, faults: dict[str, Any] | None, own_timeouts: int = 0) -> int:
    """``lockstep_faults`` of ``metrics.json`` (module docstring): the sum of the counters
    :data:`LOCKSTEP_FAULTS` names for ``link`` in its ``faults`` dict, plus ``own_timeouts``
    (the source's own waits for the firmware that timed out)."""
    f = faults or {}
    return int(sum(int(f.get(k, 0)) for k in LOCKSTEP_FAULTS[link]) + own_timeouts)


def _all(*steps: Callable[[], object]) -> None:
    """Call every step, even after one raised; raise the first error at the end."""
    first: BaseException | None = None
    for step in steps:
        try:
            step()
        except BaseException as exc:       # noqa: BLE001 - re-raised below
            first = first or exc
    if first is not None:
        raise first


class ChildSource:
    """A child process in the loop behind a simulator link (module docstring), without a
    warm-up (our autopilot: :class:`hil.autopilot_source.AutopilotSource`); a firmware that
    needs one is a :class:`FirmwareSource`.

    Subclasses set :attr:`name`, :attr:`metrics_key`, :attr:`link_kind`, make ``self.link``
    (in ``__init__`` or ``prepare``) and define :meth:`make_firmware`, ``prepare``,
    ``exchange``, ``row``; :meth:`connect`, :meth:`source_metrics`, :meth:`firmware_exit`,
    :meth:`close_client` as they need.

    Parameters
    ----------
    one_cpu : run this thread and the child (it inherits the mask) on one CPU from ``start``
        to ``finish`` (:func:`hil.placement.shared_cpu`).
    startup_max_s : simulated seconds the firmware gets to steer in :meth:`warmup`.
    stream : where the few messages go (stderr).
    """

    #: How messages name the firmware (``PX4``, ``ArduPilot``).
    name = "firmware"
    #: The mode the warm-up waits for (``Offboard``, ``GUIDED``).
    steering_mode = ""
    #: The key of the firmware's own entries in ``metrics.json``.
    metrics_key = "firmware"
    #: The link's key in :data:`LOCKSTEP_FAULTS`; None: no ``lockstep_faults`` entry.
    link_kind: str | None = None
    #: ``finish`` closes the link before stopping the firmware (True), or after (a firmware that
    #: needs its physics answered to exit cleanly: ArduPilot).
    link_closes_first = True
    extra_columns: tuple[str, ...] = ()
    swallowed: tuple[type[BaseException], ...] = (LinkClosed,)

    def __init__(self, *, one_cpu: bool = False, startup_max_s: float = 120.0, stream: TextIO | None = None) -> None:
        check_range("startup_max_s", startup_max_s, 0.0, 3600.0, low_open=True)
        self.one_cpu = one_cpu
        self.startup_max_s = startup_max_s
        self.stream = stream if stream is not None else sys.stderr
        self.link: Any = None
        self.firmware: FirmwareProcess | None = None
        self.reference: Callable[[float], float] | None = None
        self.startup_s: float | None = None
        self.cpu: int | None = None
        self._stack = contextlib.ExitStack()
        self._firmware_metrics: dict[str, Any] | None = None

    # -- what a firmware adds ----------------------------------------------------------------
    def make_firmware(self, out_dir: Path) -> FirmwareProcess:
        """The child process, not started yet, running in a folder of ``out_dir``."""
        raise NotImplementedError

    def connect(self, out_dir: Path, stop: Any) -> None:
        """Once the child runs: the link and the client wait for it (default: the link's ``start``)."""
        self.link.start(out_dir, stop)

    def source_metrics(self) -> dict[str, Any]:
        """The firmware's entries (under :attr:`metrics_key`), without ``firmware``."""
        return {}

    def firmware_metrics(self) -> dict[str, Any] | None:
        """``<metrics_key>.firmware``: where the child ran and logged, how it ended (so far)."""
        return None

    def firmware_exit(self) -> dict[str, Any]:
        """What ``finish`` writes into ``<metrics_key>.firmware`` once the child is stopped."""
        return {"exit": self.firmware.exit_reason()}

    def firmware_stop_options(self) -> dict[str, Any]:
        """Keywords of the child's ``stop``."""
        return {}

    def close_client(self) -> None:
        """Close the ground-station client."""

    def link_faults(self) -> dict[str, Any] | None:
        """The link's ``faults`` dict (for :func:`lockstep_faults`)."""
        return None

    def own_timeouts(self) -> int:
        """The source's own waits for the firmware that timed out (a lockstep fault)."""
        return 0

    # -- the life of the child -----------------------------------------------------------------
    def start(self, out_dir: Path, stop: Any = None) -> None:
        """Make the child, pin the CPU (the child inherits the mask), start it, let the link wait for it."""
        self.firmware = self.make_firmware(Path(out_dir))
        self.cpu = self._stack.enter_context(shared_cpu(self.one_cpu))
        self.firmware.start()
        self.connect(out_dir, stop)

    def gone(self, wait_s: float = 0.0) -> str | None:
        """Why the firmware is not running (exit code or signal, last console line), waiting up
        to ``wait_s`` for its exit to show; None while it runs."""
        return None if self.firmware is None else self.firmware.gone(wait_s)

    def metrics(self, wall_s: float) -> dict[str, Any]:
        """``startup_s``, ``lockstep_faults`` and the firmware's entries; ``finish`` writes how
        the child ended into this same dict (the loop writes it after)."""
        own = self.source_metrics()
        fw = self.firmware_metrics() if self.firmware is not None else None
        own["firmware"] = fw
        self._firmware_metrics = fw
        m: dict[str, Any] = {"startup_s": self.startup_s}
        if self.link_kind is not None:
            m["lockstep_faults"] = lockstep_faults(self.link_kind, self.link_faults(), self.own_timeouts())
        m.update(self.extra_metrics())
        m[self.metrics_key] = own
        return m

    def extra_metrics(self) -> dict[str, Any]:
        """Further top-level entries of ``metrics.json`` (the link's, for PX4)."""
        return {}

    def finish(self, status: str, message: str) -> None:
        """The link finished and the child stopped (in :attr:`link_closes_first` order), how it
        ended written into the metrics, the client closed, the CPU mask back; all of it even
        after a step failed."""
        def link() -> None:
            if self.link is not None:
                self.link.finish(status, message)

        def child() -> None:
            if self.firmware is not None:
                self.firmware.stop(**self.firmware_stop_options())
                if self._firmware_metrics is not None:
                    self._firmware_metrics.update(self.firmware_exit())

        order = (link, child) if self.link_closes_first else (child, link)
        _all(*order, self.close_client, self._stack.close)


class FirmwareSource(ChildSource):
    """A firmware that needs simulated time before it steers (EKF, arming): a
    :class:`ChildSource` with the warm-up of the run loop's protocol
    (:meth:`odrc.run_loop.RudderSource.warmup`).  Subclasses add :attr:`steering_mode`,
    :meth:`steering`, :meth:`statustext`, and :meth:`warmup_exchange`, :meth:`warmed_up` as
    they need."""

    def steering(self) -> bool:
        """The firmware steers (armed in its steering mode): the warm-up is over."""
        raise NotImplementedError

    def statustext(self) -> list[tuple[float, str]]:
        """The firmware's last status texts, ``(t, text)``, for the warm-up's error."""
        return []

    def not_steering(self) -> str:
        """The one-line error of a warm-up that reached :attr:`startup_max_s` without
        :meth:`steering` (a firmware may name the stage it reached: PX4's)."""
        return (f"{self.name} not armed in {self.steering_mode} after {self.startup_max_s:g} s of start-up; "
                "last messages: " + "; ".join(s for _, s in self.statustext()[-3:]))

    def warmup_exchange(self, meas: Any, k: int) -> float:
        """The rudder for warm-up step ``k`` (default: the run's exchange)."""
        return self.exchange(meas, k, False)

    def warmed_up(self, start: Any, end: Any, steps: int) -> None:
        """Called after the warm-up with the plant's measurements before and after it."""

    def warmup(self, plant: Any, stop: Any = None) -> float:
        """Step ``plant`` in lockstep until the firmware steers (:meth:`steering`); returns the
        simulated seconds it took (``startup_s``).  Raises :class:`LinkClosed` with
        :meth:`not_steering` if it does not steer after :attr:`startup_max_s`."""
        t0 = plant.time
        start = plant.measurement()
        k = 0
        while not self.steering():
            if stop is not None:
                stop.check()
            if plant.time - t0 > self.startup_max_s:
                raise LinkClosed(self.not_steering())
            plant.step(self.warmup_exchange(plant.measurement(), k))
            k += 1
        self.startup_s = plant.time - t0
        self.warmed_up(start, plant.measurement(), k)
        return self.startup_s


def run_source(sc, source, label: str, *, duration_s: float | None = None, out_dir: str | Path | None = None,
               seed: int | None = None, plots: bool = True, progress: bool | None = None,
               stream: TextIO | None = None, out_label: str | None = None):
    """Scenario ``sc`` through the one run loop with rudder source ``source``: the run's setup
    (:func:`odrc.runner.prepare_run`), its folder (``out_dir``, default
    ``runs/<scenario>-<out_label or label>-<time>``), ``label`` as the controller in the metrics
    and the titles.  Returns an :class:`odrc.run_loop.RunResult`."""
    from odrc.run_loop import run_loop
    from odrc.runner import default_out_dir, prepare_run

    setup = prepare_run(sc, seed=seed, duration_s=duration_s)
    out = Path(out_dir) if out_dir is not None else default_out_dir(sc, out_label or label)
    return run_loop(setup, source, out_dir=out, title=f"{sc.name} / {label}",
                    labels={"scenario": sc.name, "controller": label, "seed": seed}, plots=plots,
                    progress=progress, stream=stream)

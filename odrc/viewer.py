"""``odrc view``: the scenario's closed loop in MuJoCo's passive viewer, with the sea of the run.

The camera follows the hull (``mjCAMERA_TRACKING`` on the body "hull") from just below the
surface, under a translucent sea surface that moves with the waves of the run: a triangle mesh on a
grid around the hull whose nodes sit at the elevation
:func:`odrc.wave_kinematics.surface_elevation` gives there, from the plant's own wave phases
at the hull (:meth:`Plant.wave_phases`).  The MJCF's flat "surface" plane is hidden (its geom group is
switched off).  The mesh is visual only: nothing here feeds back into the physics.

``screenshot=PATH`` runs the same loop without a window, as fast as it computes, and renders
the last frame offscreen (``mujoco.Renderer``) with the same camera and sea.  Offscreen
rendering needs an OpenGL context: a display (desktop or ``xvfb-run``) or ``MUJOCO_GL=egl``
set before MuJoCo is imported (:func:`view_scenario` sets it when there is no display and
MuJoCo is not loaded yet).
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ConfigError
from .scenario import Scenario
from .strip_theory import ramp_factor
from .wave_kinematics import surface_elevation, wave_number

CAMERAS = ("track", "free")

# The hull is 5.72 m long at 5 m depth.  The camera looks at it from 14 m, 8 deg above the
# horizontal, i.e. about 2 m above the hull and 3 m below the still surface: the hull in full
# colour against the seabed, the moving sea surface overhead as a ceiling out to the edge of
# the drawn grid.  (From above, through the translucent surface, the hull washes out.)
CAMERA_DISTANCE_M = 14.0
CAMERA_ELEVATION_DEG = -8.0          # MuJoCo: negative = camera above the point it looks at
CAMERA_AZIMUTH_OFFSET_DEG = 35.0     # from the initial heading: behind the hull and to one side

SEA_RGBA_TROUGH = (0.02, 0.14, 0.35, 0.55)
SEA_RGBA_CREST = (0.70, 0.88, 1.00, 0.55)


@dataclass(frozen=True)
class SeaSurface:
    """The drawn sea: components, and a square grid of ``cells`` x ``cells`` cells, ``span_m`` a side.

    The grid is fixed to the world (nodes on multiples of the cell size) and recentred on the
    hull's cell every frame, so the surface does not slide with the hull.

    Attributes
    ----------
    amplitudes_m : (N,) elevation amplitudes a_i (m); zeros draw a flat sea
    wave_numbers_rad_m : (N,) k_i (rad/m)
    direction_rad : chi, the direction the waves travel to (rad, NED): one float for every
        component (long-crested), or (N,) one per component (short-crested)
    cells : cells along each side
    span_m : side of the square (m)
    ramp_s : the sea's ramp-in time (s; ``WaveConfig.effective_ramp_s``): the surface is drawn
        with the amplitudes the plant's loads use, r(t) a_i (:func:`odrc.strip_theory.ramp_factor`)
    """

    amplitudes_m: np.ndarray
    wave_numbers_rad_m: np.ndarray
    direction_rad: float | np.ndarray
    cells: int = 40
    span_m: float = 80.0
    ramp_s: float = 0.0
    _scale: float = field(init=False, repr=False, default=1.0)

    def __post_init__(self) -> None:
        a = np.asarray(self.amplitudes_m, dtype=float).reshape(-1)
        k = np.asarray(self.wave_numbers_rad_m, dtype=float).reshape(-1)
        if a.size != k.size:
            raise ConfigError(f"sea surface: {a.size} amplitudes for {k.size} wave numbers")
        chi = np.asarray(self.direction_rad, dtype=float)
        if chi.ndim == 0:
            chi = float(chi)
        elif chi.shape != a.shape:
            raise ConfigError(f"sea surface: {chi.size} directions for {a.size} components")
        object.__setattr__(self, "amplitudes_m", a)
        object.__setattr__(self, "wave_numbers_rad_m", k)
        object.__setattr__(self, "direction_rad", chi)
        object.__setattr__(self, "cells", int(self.cells))
        # colour scale: twice the standard deviation of eta (sqrt(sum a_i^2 / 2)), about H1/3 / 2
        object.__setattr__(self, "_scale", 2.0 * math.sqrt(0.5 * float(np.sum(a * a))) or 1.0)

    @property
    def cell_m(self) -> float:
        """Side of one cell (m)."""
        return self.span_m / self.cells

    def grid(self, hull_north_m: float, hull_east_m: float) -> tuple[np.ndarray, np.ndarray]:
        """World NED (north, east) of the mesh nodes around the hull, each (cells + 1, cells + 1) (m).

        Nodes sit on multiples of the cell size, the hull inside the central cell."""
        c, n = self.cell_m, self.cells
        j = np.arange(n + 1) - n // 2
        north = (math.floor(hull_north_m / c) + j) * c
        east = (math.floor(hull_east_m / c) + j) * c
        return np.meshgrid(north, east, indexing="ij")

    def elevation(self, phases_rad: np.ndarray, hull_north_m: float, hull_east_m: float,
                  north_m: np.ndarray, east_m: np.ndarray) -> np.ndarray:
        """eta (m, up) at world points (north, east) with the phases ``phases_rad`` at the hull."""
        return surface_elevation(phases_rad, self.wave_numbers_rad_m, self.amplitudes_m, self.direction_rad,
                                 np.asarray(north_m) - hull_north_m, np.asarray(east_m) - hull_east_m)


def sea_of_run(plant: Any, sc: Scenario | None = None, sea: Any = None) -> SeaSurface:
    """The sea the plant runs, for drawing.

    Amplitudes: ``plant.config.wave.amplitudes_m``.  Where the config has none, they are
    recovered from the scenario's :class:`odrc.scenario_objects.Sea` (``sc`` and ``sea``):
    its gains are the amplitudes for ``load = "elevation"`` and linear in them for
    ``"froude-krylov"``; a sea of given gains (the paper's) has no elevation and is drawn flat.

    Wave numbers: for encounter "follow" the plant's own kappa_i (the phase it advances along
    the hull's path), so the drawn crests travel past the hull as the plant's phases do; for
    "none" and "fixed" the plant has kappa_i = 0 (a sea standing at the hull), and the drawn
    sea takes k_i = wave_number(omega_i, seabed depth), the finite-depth dispersion relation,
    so that its pattern in space has the waves' real length.

    Directions: the config's ``component_directions_rad``, one per component (all the mean
    direction for a long-crested sea).
    """
    from .plant import kernel

    cfg = plant.config
    wv = cfg.wave
    n = wv.n
    a = np.asarray(getattr(wv, "amplitudes_m", ()), dtype=float)
    if a.size == 0:
        a = _amplitudes_from_scenario(sc, sea, n)
    if wv.encounter == "follow":
        rows = kernel.wave_rows(plant._hydro.params)
        k = np.hypot(rows[:, 3], rows[:, 4])         # |kappa_i| = k_i
    else:
        k = wave_number(np.asarray(wv.frequencies_rad_s, dtype=float), cfg.seabed_depth_m)
    if a.size != n or k.size != n:
        raise ConfigError(f"sea surface: {a.size} amplitudes and {k.size} wave numbers for {n} wave components")
    return SeaSurface(a, k, wv.component_directions_rad, ramp_s=wv.effective_ramp_s)


def _amplitudes_from_scenario(sc: Scenario | None, sea: Any, n: int) -> np.ndarray:
    """Elevation amplitudes from the scenario's sea, for a plant config without ``amplitudes_m``."""
    if sc is None or sea is None or n == 0 or sea.n != n:
        return np.zeros(n)
    from . import waves
    from .model import HULL_MASS_KG, RHO_SEAWATER_KG_M3
    from .scenario_objects import nominal_heading_rad

    w = sc.sections["wave"]
    if w["gains"] is not None:             # the paper's sea: gains of d only, no elevation
        return np.zeros(n)
    if w["load"] == "elevation":
        return sea.amplitude_scale * np.asarray(sea.gains, dtype=float)
    # the unit gains exactly as build_sea computed the gains: per-component angles, finite depth
    unit = waves.froude_krylov_gains(sea.omega, np.ones(n), w["load_depth_m"], HULL_MASS_KG / RHO_SEAWATER_KG_M3,
                                     encounter_angle_rad=sea.encounter_angles(nominal_heading_rad(sc)),
                                     water_depth_m=sc.sections["plant"]["seabed_depth_m"])
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(unit != 0.0, sea.amplitude_scale * np.asarray(sea.gains, dtype=float) / unit, 0.0)


def hull_position_ned(plant: Any) -> tuple[float, float]:
    """(north, east) of the hull body (m): its free joint's position in MuJoCo's NWU world (qpos is
    current after a step; xpos is of the step's last evaluation until the next forward pass)."""
    x, y = plant.data.qpos[0:2]
    return float(x), float(-y)


def sea_triangles(sea: SeaSurface, plant: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The sea surface now as triangles in MuJoCo's NWU world: two per grid cell.

    Returns
    -------
    origin : (2 cells^2, 3) first vertex of each triangle (m)
    edges : (2 cells^2, 3, 2) the edges from it to the second and third vertices (m)
    mean_eta : (2 cells^2,) mean elevation of the three vertices (m), for the colour

    Every vertex is a grid node (north, -east, eta(north, east)), eta from
    :meth:`SeaSurface.elevation` with the plant's wave phases at the hull; the vertex order
    makes each triangle's normal e1 x e2 point up.
    """
    hn, he = hull_position_ned(plant)
    north, east = sea.grid(hn, he)
    eta = sea.elevation(plant.wave_phases(), hn, he, north, east) * ramp_factor(plant.time, sea.ramp_s)
    nodes = np.stack([north, -east, eta], axis=-1)             # (n+1, n+1, 3), NWU
    a, b = nodes[:-1, :-1], nodes[1:, :-1]                      # (i, j), (i+1, j): b - a along +x
    c, d = nodes[1:, 1:], nodes[:-1, 1:]                        # (i+1, j+1), (i, j+1): d - a along -y
    origin = np.concatenate([a.reshape(-1, 3), c.reshape(-1, 3)])
    e1 = np.concatenate([(d - a).reshape(-1, 3), (b - c).reshape(-1, 3)])
    e2 = np.concatenate([(b - a).reshape(-1, 3), (d - c).reshape(-1, 3)])
    third = np.concatenate([d.reshape(-1, 3), b.reshape(-1, 3)])
    second = np.concatenate([b.reshape(-1, 3), d.reshape(-1, 3)])
    mean_eta = (origin[:, 2] + second[:, 2] + third[:, 2]) / 3.0
    return origin, np.stack([e1, e2], axis=2), mean_eta


def add_sea_geoms(scene: Any, sea: SeaSurface, plant: Any) -> int:
    """Append the sea surface to ``scene`` (an ``mujoco.MjvScene``) after its geoms; returns how many.

    One ``mjGEOM_TRIANGLE`` per triangle of :func:`sea_triangles`: MuJoCo draws the unit
    triangle (0,0,0), (1,0,0), (0,1,0) through the geom's frame, so ``pos`` = the first vertex
    and ``mat`` = [e1, e2, n] (columns) with size 1 place it exactly on its three vertices.
    Coloured from trough to crest, translucent, matte.
    """
    import mujoco

    origin, edges, mean_eta = sea_triangles(sea, plant)
    normal = np.cross(edges[:, :, 0], edges[:, :, 1])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    mats = np.concatenate([edges, normal[:, :, None]], axis=2).reshape(-1, 9)   # row-major 3x3
    mix = np.clip(0.5 + 0.5 * mean_eta / sea._scale, 0.0, 1.0)[:, None]
    rgba = ((1.0 - mix) * np.asarray(SEA_RGBA_TROUGH) + mix * np.asarray(SEA_RGBA_CREST)).astype(np.float32)
    start, count = scene.ngeom, origin.shape[0]
    if start + count > scene.maxgeom:
        raise RuntimeError(f"odrc view: the scene holds {scene.maxgeom} geoms, {start} used, "
                           f"{count} sea triangles needed")
    tri, size = mujoco.mjtGeom.mjGEOM_TRIANGLE, np.ones(3)
    for i in range(count):
        g = scene.geoms[start + i]
        mujoco.mjv_initGeom(g, tri, size, origin[i], mats[i], rgba[i])
        g.specular = 0.0
    scene.ngeom = start + count
    return count


def hull_camera(plant: Any, camera: str = "track") -> Any:
    """An ``mujoco.MjvCamera`` on the hull: tracking it ("track") or free, starting on it ("free")."""
    import mujoco

    if camera not in CAMERAS:
        raise ConfigError(f"camera = {camera!r}: expected one of {', '.join(CAMERAS)}")
    m, d = plant.model, plant.data
    hull = m.body("hull").id
    cam = mujoco.MjvCamera()
    mujoco.mjv_defaultFreeCamera(m, cam)
    cam.distance = CAMERA_DISTANCE_M
    cam.elevation = CAMERA_ELEVATION_DEG
    cam.azimuth = math.degrees(-plant.config.psi0_rad) + CAMERA_AZIMUTH_OFFSET_DEG   # NWU yaw = -psi
    cam.lookat[:] = d.xpos[hull]
    if camera == "track":
        cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        cam.trackbodyid = hull
    return cam


def _set_camera(dst: Any, src: Any) -> None:
    for name in ("type", "trackbodyid", "fixedcamid", "distance", "elevation", "azimuth"):
        setattr(dst, name, getattr(src, name))
    dst.lookat[:] = src.lookat


def _hide_flat_surface(model: Any, opt: Any) -> None:
    """Switch off the geom group of the MJCF's flat "surface" plane (the mesh replaces it)."""
    try:
        group = int(model.geom("surface").group[0])
    except KeyError:
        return
    opt.geomgroup[group] = 0


def render_frame(plant: Any, sea: SeaSurface, cam: Any, *, width: int = 1280, height: int = 720) -> np.ndarray:
    """The scene now, offscreen, as an (height, width, 3) uint8 image, with the sea surface."""
    import mujoco

    with mujoco.Renderer(plant.model, height=height, width=width) as renderer:
        opt = mujoco.MjvOption()
        _hide_flat_surface(plant.model, opt)
        renderer.update_scene(plant.data, camera=cam, scene_option=opt)
        add_sea_geoms(renderer.scene, sea, plant)
        return renderer.render().copy()


def save_png(image: np.ndarray, path: str | Path) -> Path:
    """Write an RGB image as PNG (matplotlib, a dependency already)."""
    import matplotlib.image

    p = _screenshot_path(path)
    matplotlib.image.imsave(p, image)
    return p


def _screenshot_path(path: str | Path) -> Path:
    """``path`` if its folder exists, else the one-line error (checked before a run, too)."""
    p = Path(path)
    if p.parent and not p.parent.is_dir():
        raise ConfigError(f"--screenshot {path}: the folder {p.parent} does not exist")
    return p


def _prefer_egl_without_display() -> None:
    """Headless offscreen rendering: MUJOCO_GL=egl, if MuJoCo has not chosen its GL yet."""
    if "mujoco" in sys.modules or os.environ.get("MUJOCO_GL") or sys.platform != "linux":
        return
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        os.environ["MUJOCO_GL"] = "egl"


def view_scenario(sc: Scenario, *, controller: str | None = None, duration_s: float | None = None,
                  screenshot: str | Path | None = None, camera: str = "track") -> int:
    """Run the scenario's closed loop and show it in ``mujoco.viewer`` until the window closes.

    Parameters
    ----------
    sc : Scenario
        The scenario, run as ``odrc run`` runs it (same controller, plant and sea).
    controller : str, optional
        An in-process controller name; default the scenario's.
    duration_s : float, optional
        Simulated seconds; default the scenario's.
    screenshot : path, optional
        Run without a window, as fast as possible, and write the last frame as PNG here.
    camera : {"track", "free"}
        "track" follows the hull; "free" starts on the hull and leaves the camera to the mouse
        (the viewer's left panel also switches a tracking camera to "Free").
    """
    if camera not in CAMERAS:
        raise ConfigError(f"camera = {camera!r}: expected one of {', '.join(CAMERAS)}")
    if screenshot is not None:
        _screenshot_path(screenshot)            # a bad path is refused before the run, not after
        _prefer_egl_without_display()
    from .plant import Plant
    from .runner import controller_source, prepare_run

    source = controller_source(sc, controller)      # a bad plug-in is refused before the window opens
    setup = prepare_run(sc, duration_s=duration_s)
    with Plant(setup.plant) as plant:
        cadence = source.prepare(plant, setup)      # the controller exactly as `odrc run` builds it
        sea = sea_of_run(plant, sc, setup.sea)
        cam = hull_camera(plant, camera)

        def advance(k: int) -> None:
            plant.step(source.exchange(plant.measurement(), k, False), cadence.steps_per_exchange)

        if screenshot is not None:
            k = 0
            while plant.time < setup.duration_s:
                advance(k)
                k += 1
            path = save_png(render_frame(plant, sea, cam), screenshot)
            print(f"odrc view: wrote {path} (t = {plant.time:.2f} s)")
            return 0

        import mujoco.viewer

        with mujoco.viewer.launch_passive(plant.model, plant.data) as viewer:
            with viewer.lock():
                _set_camera(viewer.cam, cam)
                _hide_flat_surface(plant.model, viewer.opt)
            start = time.monotonic()
            k = 0
            while viewer.is_running() and plant.time < setup.duration_s:
                advance(k)
                k += 1
                with viewer.lock():
                    viewer.user_scn.ngeom = 0
                    add_sea_geoms(viewer.user_scn, sea, plant)
                viewer.sync()
                lag = plant.time - (time.monotonic() - start)
                if lag > 0:
                    time.sleep(lag)
    return 0

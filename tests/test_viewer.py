"""``odrc view``: the sea surface it draws, the camera that follows the hull, an offscreen frame.

Real MuJoCo throughout.  The offscreen render runs in a subprocess with MUJOCO_GL=egl (MuJoCo
picks its GL backend at import, so the pytest process cannot switch it).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from odrc.plant import Plant
from odrc.runner import prepare_run
from odrc.scenario import load_scenario
from odrc.strip_theory import ramp_factor
from odrc.viewer import add_sea_geoms, hull_camera, hull_position_ned, sea_of_run, sea_triangles
from odrc.wave_kinematics import surface_elevation, wave_number


def test_surface_elevation_is_the_direct_sum():
    rng = np.random.default_rng(3)
    th, k, a = rng.uniform(0, 6, 7), rng.uniform(0.01, 0.5, 7), rng.uniform(0, 1.5, 7)
    chi = 0.7
    dn, de = rng.uniform(-40, 40, (5, 4)), rng.uniform(-40, 40, (5, 4))
    eta = surface_elevation(th, k, a, chi, dn, de)
    assert eta.shape == (5, 4)
    direct = np.zeros((5, 4))
    for i in range(7):
        for r in range(5):
            for c in range(4):
                direct[r, c] += a[i] * np.cos(th[i] - k[i] * (dn[r, c] * np.cos(chi) + de[r, c] * np.sin(chi)))
    np.testing.assert_allclose(eta, direct, rtol=0, atol=1e-12)
    # a crest at the reference point is a crest one wavelength down-wave, a trough half of one
    lam = 2 * np.pi / 0.1
    e = np.array([np.cos(chi), np.sin(chi)])
    vals = surface_elevation([0.0], [0.1], [2.0], chi, [0, lam * e[0], 0.5 * lam * e[0]],
                             [0, lam * e[1], 0.5 * lam * e[1]])
    np.testing.assert_allclose(vals, [2.0, 2.0, -2.0], atol=1e-12)
    assert surface_elevation([], [], [], 0.0, np.ones(3), 0.0).tolist() == [0.0, 0.0, 0.0]


@pytest.fixture
def moderate():
    sc = load_scenario("moderate")
    setup = prepare_run(sc, duration_s=10.0)
    with Plant(setup.plant) as plant:
        yield sc, setup, plant


def test_the_sea_of_the_run_has_the_plants_phase_at_the_hull(moderate):
    sc, setup, plant = moderate
    plant.reset()
    plant.step(0.02, 1250)                        # 5 s: the hull has moved and turned a little
    sea = sea_of_run(plant, sc, setup.sea)
    assert sea.amplitudes_m.size == setup.plant.wave.n and np.all(sea.amplitudes_m >= 0)
    assert np.max(sea.amplitudes_m) > 0.1         # a 2 m sea
    hn, he = hull_position_ned(plant)
    theta = plant.wave_phases()
    eta_hull = sea.elevation(theta, hn, he, hn, he)
    np.testing.assert_allclose(eta_hull, np.sum(sea.amplitudes_m * np.cos(theta)), rtol=0, atol=1e-12)
    m = plant.measurement()
    assert (hn, he) == pytest.approx((m.x, m.y), abs=1e-12)
    # the waves' real lengths (finite depth) and directions (short-crested), the plant's ramp
    wv = setup.plant.wave
    np.testing.assert_allclose(sea.wave_numbers_rad_m, wave_number(np.array(wv.frequencies_rad_s),
                                                                   setup.plant.seabed_depth_m), rtol=1e-12)
    np.testing.assert_array_equal(sea.direction_rad, wv.component_directions_rad)
    assert len(set(np.round(sea.direction_rad, 6))) > 1 and sea.ramp_s == wv.effective_ramp_s == 30.0


def test_every_triangle_vertex_and_every_geom_sits_on_the_elevation(moderate):
    sc, setup, plant = moderate
    plant.reset()
    plant.step(-0.05, 1000)
    sea = sea_of_run(plant, sc, setup.sea)
    # during the 30 s ramp-in the surface is drawn at r(t) of the amplitudes, as the loads see it
    r = ramp_factor(plant.time, sea.ramp_s)
    assert 0.0 < r < 0.1
    origin, _, _ = sea_triangles(sea, plant)
    hn, he = hull_position_ned(plant)
    np.testing.assert_allclose(origin[:, 2], r * sea.elevation(plant.wave_phases(), hn, he, origin[:, 0],
                                                               -origin[:, 1]), atol=1e-12)
    plant.step(-0.05, 8000)                        # past the ramp: the full sea
    hn, he = hull_position_ned(plant)
    theta = plant.wave_phases()
    scn = mujoco.MjvScene(plant.model, 2 * sea.cells**2 + 10)
    scn.ngeom = 3                                  # geoms already in the scene are kept
    count = add_sea_geoms(scn, sea, plant)
    assert count == 2 * sea.cells**2 and scn.ngeom == 3 + count
    origin, edges, _ = sea_triangles(sea, plant)
    verts = [origin, origin + edges[:, :, 0], origin + edges[:, :, 1]]
    for v in verts:                                # NWU: north = x, east = -y, up = z
        np.testing.assert_allclose(v[:, 2], sea.elevation(theta, hn, he, v[:, 0], -v[:, 1]), atol=1e-9)
    # the geoms MuJoCo draws: pos = first vertex, mat columns = the two edges and the up normal
    z_range = np.ptp(origin[:, 2])
    assert z_range > 0.2                           # the surface is not flat in a 2 m sea
    for i in (0, 17, count // 2, count - 1):
        g = scn.geoms[3 + i]
        assert g.type == mujoco.mjtGeom.mjGEOM_TRIANGLE
        np.testing.assert_allclose(g.pos, origin[i], atol=1e-5)
        mat = np.asarray(g.mat).reshape(3, 3)
        np.testing.assert_allclose(mat[:, :2], edges[i], atol=1e-5)
        assert mat[2, 2] > 0.9                     # normal up
        assert g.pos[2] == pytest.approx(sea.elevation(theta, hn, he, g.pos[0], -g.pos[1]), abs=1e-5)
    # the grid covers the hull, on world-fixed nodes
    north, east = sea.grid(hn, he)
    assert north.min() < hn < north.max() and east.min() < he < east.max()
    assert np.allclose(north / sea.cell_m, np.round(north / sea.cell_m))
    assert north.max() - north.min() == pytest.approx(sea.span_m)


def test_calm_and_gain_only_seas_are_drawn_flat():
    for name in ("calm", "paper"):
        sc = load_scenario(name)
        setup = prepare_run(sc, duration_s=1.0)
        with Plant(setup.plant) as plant:
            plant.step(0.0, 50)
            sea = sea_of_run(plant, sc, setup.sea)
            origin, _, _ = sea_triangles(sea, plant)
            assert np.all(origin[:, 2] == 0.0), name


def test_the_camera_tracks_the_hull(moderate):
    sc, setup, plant = moderate
    plant.reset()
    cam = hull_camera(plant)
    assert cam.type == mujoco.mjtCamera.mjCAMERA_TRACKING and cam.trackbodyid == plant.model.body("hull").id
    opt, pert = mujoco.MjvOption(), mujoco.MjvPerturb()
    scn = mujoco.MjvScene(plant.model, 1000)
    hull = plant.model.body("hull").id
    mujoco.mjv_updateScene(plant.model, plant.data, opt, pert, cam, mujoco.mjtCatBit.mjCAT_ALL, scn)
    start = plant.data.xpos[hull].copy()
    np.testing.assert_allclose(cam.lookat, plant.data.subtree_com[hull], atol=1e-9)
    plant.step(0.1, 2500)                          # 10 s at 2 m/s: 20 m further on
    moved = plant.data.xpos[hull].copy()
    assert np.linalg.norm(moved - start) > 10.0
    mujoco.mjv_updateScene(plant.model, plant.data, opt, pert, cam, mujoco.mjtCatBit.mjCAT_ALL, scn)
    np.testing.assert_allclose(cam.lookat, plant.data.subtree_com[hull], atol=1e-9)
    np.testing.assert_allclose(cam.lookat, moved, atol=1e-3)   # the rudder's 1 g barely moves the COM
    # the camera sits below the still surface and above the hull, 14 m away
    head = np.mean([scn.camera[0].pos, scn.camera[1].pos], axis=0)
    assert moved[2] < head[2] < 0.0
    assert np.linalg.norm(head - moved) == pytest.approx(cam.distance, rel=0.05)
    free = hull_camera(plant, "free")
    assert free.type == mujoco.mjtCamera.mjCAMERA_FREE
    np.testing.assert_allclose(free.lookat, moved)


_RENDER = """
import json, sys
import numpy as np
from odrc.scenario import load_scenario
from odrc.viewer import view_scenario
import matplotlib.image
view_scenario(load_scenario("moderate"), duration_s=4.0, screenshot=sys.argv[1])
img = (matplotlib.image.imread(sys.argv[1])[..., :3] * 255).astype(int)
h, w, _ = img.shape
centre = img[h // 4: 3 * h // 4, w // 4: 3 * w // 4].reshape(-1, 3)
r, g, b = centre.T
yellow = (r > 150) & (g > 100) & (b < 0.6 * g) & (r > b + 80)
print(json.dumps({"shape": [h, w], "yellow": int(yellow.sum())}))
"""


def test_a_headless_screenshot_shows_the_hull(tmp_path):
    png = tmp_path / "view.png"
    env = dict(os.environ, MUJOCO_GL="egl")
    env.pop("DISPLAY", None)
    out = subprocess.run([sys.executable, "-c", _RENDER, str(png)], capture_output=True, text=True, env=env,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["shape"] == [720, 1280]
    assert res["yellow"] > 2000, res               # the hull's yellow material, in the centre
    assert "wrote" in out.stdout and png.stat().st_size > 10_000


def test_a_screenshot_into_a_missing_folder_is_refused_before_the_run(tmp_path):
    """One line, exit 2, and no run: the path is checked before the scenario starts."""
    missing = tmp_path / "no" / "such" / "x.png"
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    r = subprocess.run([sys.executable, "-m", "odrc", "view", "--scenario", "moderate", "--duration", "600",
                        "--screenshot", str(missing)], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [f"odrc: error: --screenshot {missing}: the folder {missing.parent} "
                                            "does not exist"]
    assert not missing.parent.exists()

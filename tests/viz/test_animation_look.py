"""The wildfire animation, frame by frame: EC and fire apart, even to colour-blind eyes; the
priorities visible under the fire; flights drawn only from live UAVs; the file mode of the umask; a fire that
lasts the whole mission of the shipped scenario."""

import os
import tomllib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from conftest import run_cli

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "scenarios" / "dynamic-wildfire.toml"
# A small, lively fire: it spreads and burns out within the 120 slots, and the EC re-allocates every 20.
FIRE = [str(SCENARIO), "--runs", "2", "--episodes", "3", "--steps", "40", "--grid", "12", "--regions", "9",
        "--set", "plugin.wildfire.ignitions=[[1, 10]]", "--set", "plugin.wildfire.spread=0.3",
        "--set", "plugin.wildfire.burn_steps=10", "--set", "dynamics.check_every=20", "--set", "disaster.every=4",
        "--quiet"]


@pytest.fixture(scope="module")
def rec(tmp_path_factory):
    out = tmp_path_factory.mktemp("look") / "fire"
    r = run_cli("run", *FIRE, "--positions", "--every", "2", "--out", out)
    assert r.returncode == 0, r.stderr
    return out


@pytest.fixture(scope="module")
def scene(rec):
    from uavsim.viz import animate

    from uavsim.io.outfolder import read_manifest

    record = animate.Record(rec, 0, read_manifest(rec))
    s = animate.Scene(record, np.arange(len(record.time)))
    yield s
    from uavsim.viz import style

    style.plt().close(s.fig)


def _pixels(scene, k):
    """Frame ``k`` as an RGB array (rows from the top), and a function from data (x, y) to its pixel."""
    from uavsim.viz import animate

    scene.draw(k)
    rgb = np.asarray(animate.canvas_image(scene.fig).convert("RGB"), dtype=float)
    height = rgb.shape[0]

    def at(x, y):
        px, py = scene.ax.transData.transform((x, y))
        return rgb[int(round(height - py)), int(round(px))]
    return rgb, at


def _linear(rgb):
    c = np.asarray(rgb, dtype=float) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


#: Machado, Oliveira and Fernandes (2009), full severity, on linear RGB.
CVD = {"deuteranopia": [[0.367322, 0.860646, -0.227968], [0.280085, 0.672501, 0.047413],
                        [-0.011820, 0.042940, 0.968881]],
       "protanopia": [[0.152286, 1.052583, -0.204868], [0.114503, 0.786281, 0.099216],
                      [-0.003882, -0.048116, 1.051998]],
       "tritanopia": [[1.255528, -0.076749, -0.178779], [-0.078411, 0.930809, 0.147602],
                      [0.004733, 0.691367, 0.303900]]}


@pytest.mark.slow
def test_the_ec_and_a_burning_cell_differ_in_shape_and_colour_also_to_colour_blind_eyes(scene):
    from uavsim.viz import animate

    k = next(k for k in range(len(scene.frames)) if (scene.hazard[scene.frames[k]] > 0).any())
    _, at = _pixels(scene, k)
    ec = scene.rec.nodes[scene.frames[k]][2]
    y, x = np.argwhere(scene.hazard[scene.frames[k]] > 0)[0]  # a burning cell (rows are y)
    ec_rgb, fire_rgb = at(ec[0], ec[1]), at(x + 0.1, y + 0.1)  # the tile's middle (its grout is at the lower left)
    assert np.allclose(fire_rgb, np.array(scene.fire[:3]) * 255, atol=3)  # what the legend calls burning
    assert np.abs(ec_rgb - fire_rgb).max() > 80
    for name, m in CVD.items():
        seen_ec, seen_fire = np.asarray(m) @ _linear(ec_rgb), np.asarray(m) @ _linear(fire_rgb)
        assert np.abs(seen_ec - seen_fire).max() > 0.15, name
    assert scene.ec.get_marker() == animate.EC_MARKER != "s"  # and not the fire's square


def test_the_priorities_show_under_the_fire(scene):
    from uavsim.viz.animate import SUB

    frames = [k for k in range(len(scene.frames)) if (scene.hazard[scene.frames[k]] > 0).sum() >= 3]
    assert frames
    k = frames[-1]
    i = scene.frames[k]
    scene.draw(k)
    image = np.asarray(scene.image.get_array())
    prio = scene.rec.priority[i]
    for y, x in np.argwhere(scene.hazard[i] > 0):
        region = scene.cell_region[y, x]
        shade = scene.cmap(0.05 + 0.6 * scene.norm(prio[region]))
        assert np.allclose(image[y * SUB, x * SUB], shade)  # the grout: the region's priority
        assert np.allclose(image[y * SUB + 2, x * SUB + 2], scene.fire)  # the tile: the fire
    assert [t.get_text() for t in scene.region_labels] == [f"R{r} {p:.2f}" for r, p in enumerate(prio)]
    assert len({t.get_text() for t in scene.region_labels}) > 1


def test_flight_lines_start_at_take_off_and_end_at_a_live_uav(scene):
    shown = 0
    for k in range(len(scene.frames)):
        i = scene.frames[k]
        pos, segments = scene.positions(i)
        live = scene.live(i)
        for seg in segments:
            end = np.asarray(seg[-1])
            owners = [u for u in np.flatnonzero(live) if np.allclose(pos[u], end)]
            assert owners, (k, seg)
            assert any(tuple(f[2:4]) == tuple(seg[0]) for f in scene.rec.flights if f[1] in owners)
        shown += len(segments)
    assert shown > 0  # the test saw flights


def test_no_flight_line_for_a_uav_that_is_not_alive(scene):
    import copy

    rec = copy.copy(scene.rec)
    t0, u = scene.rec.flights[0][0], int(scene.rec.flights[0][1])
    k = int(np.flatnonzero(scene.rec.time > t0)[0])
    before = len(scene.positions(k)[1])
    rec.alive = scene.rec.alive.copy()
    rec.alive[k, u] = False
    original, scene.rec = scene.rec, rec
    try:
        assert len(scene.positions(k)[1]) == before - sum(1 for f in original.flights
                                                          if f[1] == u and f[0] < original.time[k]
                                                          <= f[0] + max(f[6], 2 * scene.stride))
    finally:
        scene.rec = original


@pytest.mark.slow
@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o027, 0o640)])
def test_the_animation_file_follows_the_umask(rec, tmp_path, umask, mode):
    from uavsim.cli import main

    old = os.umask(umask)
    try:
        assert main(["animate", str(rec), "--every", "10", "--quiet", "--out", str(tmp_path / "a.gif")]) == 0
        assert main(["animate", str(rec), "--quiet", "--out", str(tmp_path / "a.png")]) == 0
    finally:
        os.umask(old)
    for name in ("a.gif", "a.png"):
        assert (tmp_path / name).stat().st_mode & 0o777 == mode, name
    with Image.open(tmp_path / "a.gif") as im:
        assert im.n_frames == 6
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif", "a.png"]  # no temporary file left


def test_the_shipped_wildfire_burns_until_the_end_of_the_mission():
    """The scenario's fire, on its grid and schedule: cells still burn, and change, in the last tenth."""
    import sys

    sys.path.insert(0, str(ROOT / "plugins"))
    from wildfire import Wildfire

    from uavsim.physics.topology import Regions

    s = tomllib.loads(SCENARIO.read_text())
    grid, m = s["world"]["grid"], int(round(s["world"]["regions"] ** 0.5))
    fire_steps = s["episodes"] * s["steps"] // s["disaster"]["every"]
    for seed in range(8):
        fire = Wildfire(s["plugin"]["wildfire"], Regions((grid, grid), (m, m)), np.random.default_rng(seed))
        late = []
        for step in range(fire_steps):
            fire.step()
            if step >= 0.9 * fire_steps:
                late.append(fire.hazard().copy())
        assert all(h.max() == 1 for h in late[:len(late) // 2]), seed  # still burning at 90-95% of the mission
        assert any((a != b).any() for a, b in zip(late, late[1:])), seed  # and the picture still changes


@pytest.mark.slow
def test_the_last_frames_of_the_shipped_wildfire_differ(tmp_path):
    out = tmp_path / "wf"
    r = run_cli("run", SCENARIO, "--runs", "1", "--positions", "--every", "100", "--quiet", "--out", out)
    assert r.returncode == 0, r.stderr
    with np.load(out / "positions.npz") as z:
        hazard = z["run0_hazard"]
    last = hazard[-5:]
    assert (last == 1).any(axis=(1, 2)).all()  # burning in each of the last 500 slots' frames
    assert all((a != b).any() for a, b in zip(last, last[1:]))

"""SceneOverlay (runs/scene.py): fixed inputs -> the arrows' poses and
lengths and the torque discs' colours it draws; the recorded replay holds
them; `simulate --meshcat` serves on localhost until Ctrl-C."""

import base64
import os
import re
import signal
import subprocess
import sys
import time
import urllib.request

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from exo_drake.config.scenario import load_scenario
from exo_drake.runs import scene
from exo_drake.runs.simulation import run_simulation
from exo_drake.runs.viewer import start_meshcat
from exo_drake.station import make_station
from exo_drake.station.cuffs import CUFF_NAMES


class FakeMeshcat:
    """Records what SceneOverlay sends (the last value per path)."""

    def __init__(self):
        self.objects, self.transforms, self.props = {}, {}, {}

    def Delete(self, path):
        pass

    def SetObject(self, path, shape, rgba):
        self.objects[path] = (shape, rgba)

    def SetTransform(self, path, X, time_in_recording=None):
        self.transforms[path] = X

    def SetProperty(self, path, prop, value, time_in_recording=None):
        self.props[(path, prop)] = value


@pytest.fixture(scope="module")
def drawn():
    sc = load_scenario(None, ["duration=2"])
    b = DiagramBuilder()
    station = make_station(sc, builder=b)
    m = FakeMeshcat()
    overlay = scene.SceneOverlay(station, m, publish_period=1 / 32)
    ctx = overlay.CreateDefaultContext()
    pctx = station.plant.CreateDefaultContext()
    x = station.plant.GetPositionsAndVelocities(pctx)
    wrench = np.zeros(21)
    k = CUFF_NAMES.index("left_thigh")
    wrench[3 * k:3 * k + 3] = [100.0, 0.0, 1.0]      # 100 N forward
    grf = np.array([0.0, 500.0, -50.0, 200.0])
    tau = np.array([0.0, 30.0, -30.0, 0.0, 100.0])   # LH +range, LK -range, ...
    for i, v in enumerate((x, wrench, grf, tau)):
        overlay.get_input_port(i).FixValue(ctx, v)
    overlay.ForcedPublish(ctx)
    return station, m, pctx


def test_cuff_arrow_from_the_cuff_frame_along_the_force(drawn):
    station, m, pctx = drawn
    path = f"{scene.PREFIX}/cuff_force/left_thigh"
    X = m.transforms[path]
    p = station.cuffs["left_thigh"].exo_frame.CalcPoseInWorld(pctx).translation()
    np.testing.assert_allclose(X.translation(), p, atol=1e-12)
    # +z of the arrow along world +x (the force), 100 N x 0.002 m/N = 0.2 m
    np.testing.assert_allclose(X.rotation().matrix()[:, 2], [1, 0, 0], atol=1e-12)
    assert m.props[(f"{path}/shaft", "scale")] == pytest.approx([1, 1, 0.2])
    np.testing.assert_allclose(m.transforms[f"{path}/head"].translation(),
                               [0, 0, 0.2])
    # a cuff without force: a zero-length (1e-4 m) arrow
    assert m.props[(f"{scene.PREFIX}/cuff_force/trunk_brace/shaft", "scale")][2] \
        == pytest.approx(1e-4)


def test_ground_arrows_from_the_ground_under_each_ankle(drawn):
    station, m, pctx = drawn
    for side, force, length in (("left", [0, 0, 500], 1.0),
                                ("right", [-50, 0, 200], np.hypot(50, 200) * 0.002)):
        X = m.transforms[f"{scene.PREFIX}/ground_force/{side}"]
        ankle = station.exo.bodies[f"{side}_foot"].body_frame() \
            .CalcPoseInWorld(pctx).translation()
        np.testing.assert_allclose(X.translation(), [ankle[0], ankle[1], 0.0],
                                   atol=1e-12)
        f = np.array(force, float)
        np.testing.assert_allclose(X.rotation().matrix()[:, 2],
                                   f / np.linalg.norm(f), atol=1e-12)
        assert m.props[(f"{scene.PREFIX}/ground_force/{side}/shaft",
                        "scale")][2] == pytest.approx(length)


def test_torque_discs_show_one_colour_bin_each(drawn):
    _, m, _ = drawn
    visible = {j: [k for k in range(scene.TORQUE_BINS)
                   if m.props.get((f"{scene.PREFIX}/torque/{j}/{k}", "visible"))]
               for j in range(4)}
    # +30 Nm: the last bin; -30: the first; 0: the middle; 100 clipped: last
    # (bins 60 Nm / 8 = 7.5 Nm apart)
    assert visible == {0: [8], 1: [0], 2: [4], 3: [8]}


def test_torque_bins_and_colours():
    n = scene.TORQUE_BINS
    assert [scene.torque_bin(t, 30.0) for t in (-1e9, -30, -7.5, 0, 7.5,
                                                30, float("nan"))] \
        == [0, 0, 4 - 1, 4, 4 + 1, n - 1, 4]
    c = scene.torque_colors()
    assert len(c) == n
    assert (c[0].r(), c[0].g(), c[0].b()) == pytest.approx((0.0, 0.447, 0.698))
    assert (c[-1].r(), c[-1].g(), c[-1].b()) == pytest.approx((0.835, 0.369, 0.0))
    assert (c[4].r(), c[4].g(), c[4].b()) == pytest.approx((0.85, 0.85, 0.85))


def test_the_treadmill_deck_moves_with_the_belt_speed(drawn):
    station, m, _ = drawn
    assert f"{scene.PREFIX}/belt" in m.objects
    assert station.scenario.speed == pytest.approx(1.1 / 3.6)
    # the forced publish at t = 0: the deck at x = 0
    np.testing.assert_allclose(
        m.transforms[f"{scene.PREFIX}/treadmill"].translation(), 0.0)


def _blobs(html: str) -> bytes:
    out = b""
    for x in re.findall(r"([A-Za-z0-9+/=]{100,})", html):
        try:
            out += base64.b64decode(x)
        except ValueError:
            pass
    return out


@pytest.mark.slow
def test_the_record_file_replays_the_scene(tmp_path):
    sc = load_scenario(None, ["duration=0.3"])
    html = tmp_path / "replay.html"
    run_simulation(sc, record_html=html)
    blobs = _blobs(html.read_text())
    assert b"set_animation" in blobs
    # the person's body and the exo (the plant's illustration geometry)
    for body in (b"person/hat", b"person/left_shank", b"x2/backpack",
                 b"x2/right_foot"):
        assert b"/drake/visualizer/" + body in blobs, body
    for path in ("cuff_force/left_thigh", "ground_force/right", "treadmill",
                 "torque/3/", "belt"):
        assert path.encode() in blobs, path
    # animated: every arrow's length (scale) and the discs' visibility
    assert blobs.count(b"scale") >= len(CUFF_NAMES) + 2
    assert b"visible" in blobs


def test_meshcat_listens_on_localhost_unless_asked():
    m = start_meshcat()
    assert m.web_url().startswith("http://localhost:")
    with pytest.raises(ValueError, match="meshcat port"):
        start_meshcat(port=80)
    with pytest.raises(ValueError, match="meshcat host"):
        start_meshcat(host=" ")


@pytest.mark.slow
def test_simulate_meshcat_serves_until_ctrl_c(tmp_path):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen(
        [sys.executable, "-m", "exo_drake.cli.main", "simulate", "--meshcat",
         "--duration", "0.3", "--out", str(tmp_path / "run"), "-q"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
        # a suite run as a background job ignores SIGINT: the child must not
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    url, lines = None, []
    t0 = time.monotonic()
    try:
        while time.monotonic() - t0 < 300:
            line = p.stdout.readline()
            if not line:
                break
            lines.append(line)
            m = re.search(r"Meshcat serving at (http://\S+)", line)
            if m:
                url = m.group(1)
                break
        assert url is not None, "".join(lines)
        assert url.startswith("http://localhost:")
        time.sleep(2.0)
        assert p.poll() is None, "exited instead of serving"
        with urllib.request.urlopen(url, timeout=10) as r:
            assert r.status == 200
        p.send_signal(signal.SIGINT)
        assert p.wait(timeout=30) == 0
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()

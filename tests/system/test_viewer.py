"""The recording as a user reviews it: served by the rerun web viewer on loopback, opened in headless Chromium.

Needs Debian's `chromium` and the `playwright` Python package (driven with that executable: no browser
download). Where either is missing the test is skipped with the reason, or fails under
SWARMSPLIT_REQUIRE_SYSTEM=1 (`.ci/run` installs both and sets it).
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from swarmsplit.tools.review.viewer import find_chromium, paper_panels_drawn, read_png
from swarmsplit.world.recording import save_paper_blueprint
from tests.conftest import require

pytestmark = pytest.mark.timeout(400)


@pytest.fixture
def recorded_run(tmp_path: Path) -> Path:
    out = tmp_path / "run"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "swarmsplit.tools.cli",
            "run",
            "--transport",
            "inproc",
            "--out",
            str(out),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    save_paper_blueprint(out / "reproduce.rbl")
    return out


def test_view_screenshot_of_a_default_run_shows_the_papers_panels_coloured_by_subgroup_with_the_stimulus_window(
    cli, recorded_run: Path, tmp_path: Path
):
    require(find_chromium() is not None, "Debian's chromium is not installed (apt-get install chromium)")
    require(importlib.util.find_spec("playwright") is not None, "the playwright package is not installed")
    shot = tmp_path / "viewer.png"
    r = cli.run("view", str(recorded_run), "--screenshot", str(shot), timeout=200)
    assert r.returncode == 0, r.stdout + r.stderr[-3000:]
    assert f"screenshot: {shot}" in r.stdout and "Traceback" not in r.stderr
    image = read_png(shot)
    assert image.std() > 10, "the screenshot is blank"
    assert paper_panels_drawn(image, 10), f"the panels did not appear; see {shot}"
    leftovers = [p for p in _processes_naming(recorded_run / "run.rrd") if p != os.getpid()]
    assert leftovers == [], "the web viewer it served was left running"


def _two_robots(path: Path, upper: tuple[float, float], lower: tuple[float, float]) -> Path:
    """A recording of one frame: robot 0 (blue) at `upper`, robot 1 (orange) at `lower`, both heading +x."""
    from swarmsplit.world.recording import Recorder
    from swarmsplit.world.scenario import load_scenario
    from swarmsplit.world.sim import World

    world = World(load_scenario(None, {"run.robots": 2, "run.duration_s": 1.0}))
    world.pose[:] = [[upper[0], upper[1], 0.0], [lower[0], lower[1], 0.0]]
    world.history_labels[0] = [0, 1]  # two groups: robot 0 in the first colour, robot 1 in the second
    Recorder(path, run_id="orientation", world=world).close(world)
    return path


def test_the_viewer_draws_y_up_as_the_figures_do(tmp_path: Path):
    require(find_chromium() is not None, "Debian's chromium is not installed (apt-get install chromium)")
    require(importlib.util.find_spec("playwright") is not None, "the playwright package is not installed")
    from swarmsplit.tools.review.viewer import has_colour, screenshot, serve_web
    from swarmsplit.world.recording import PALETTE

    rrd = _two_robots(tmp_path / "two.rrd", upper=(0.0, 0.3), lower=(0.0, -0.3))
    png = tmp_path / "two.png"

    def panel(im: np.ndarray) -> np.ndarray:  # the trajectories' panel, below the viewer's own header
        return im[int(0.08 * im.shape[0]) :, : im.shape[1] // 2, :3]

    with serve_web(rrd) as viewer:
        drawn = lambda im: has_colour(panel(im), PALETTE[0]) and has_colour(panel(im), PALETTE[1])  # noqa: E731
        _title, image = screenshot(viewer.url, png, ready=drawn, timeout_s=120.0, settle=True)
    left = panel(image).astype(int)
    rows = {}
    for rid in (0, 1):
        hit = np.all(np.abs(left - PALETTE[rid].astype(int)) <= 30, axis=-1)
        assert hit.sum() >= 20, f"robot {rid} is not drawn; see {png}"
        rows[rid] = float(np.nonzero(hit)[0].mean())
    assert rows[0] < rows[1], f"the robot at +y is drawn below the one at -y (rows {rows}); see {png}"


def test_a_1000_robot_recording_opens_in_the_web_viewer_and_answers_a_click(tmp_path: Path):
    require(find_chromium() is not None, "Debian's chromium is not installed (apt-get install chromium)")
    require(importlib.util.find_spec("playwright") is not None, "the playwright package is not installed")
    from swarmsplit.tools.experiment.launch import RunRequest, run
    from swarmsplit.tools.review.viewer import time_viewer
    from swarmsplit.world.scenario import load_scenario

    out = tmp_path / "n1000"
    scenario = load_scenario(
        None, {"run.robots": 1000, "run.duration_s": 3.0, "stimulus.t_on": 1.0, "stimulus.t_off": 2.0}
    )
    assert run(RunRequest(scenario, "calibrated", out, transport="inproc", progress=False)).exit_code == 0
    timing = time_viewer(out / "run.rrd", tmp_path / "n1000.png", timeout_s=150.0)
    assert timing.loaded_s is not None, f"the viewer did not draw the recording; see {tmp_path / 'n1000.png'}"
    assert timing.click_s is not None, "a click on the timeline did not redraw the viewer: it is not interactive"


def _processes_naming(path: Path) -> list[int]:
    """Processes whose command line holds this path (a check for leftovers, not a way to stop them)."""
    out = []
    for entry in Path("/proc").iterdir():
        try:
            if entry.name.isdigit() and str(path).encode() in (entry / "cmdline").read_bytes():
                out.append(int(entry.name))
        except OSError:
            continue
    return out


def test_the_panel_check_fails_on_a_blank_page():
    assert not paper_panels_drawn(np.full((900, 1400, 4), 255, dtype=np.uint8), 5)


def test_sigterm_to_view_web_stops_the_web_viewer_it_started(cli, recorded_run: Path):
    import signal
    import urllib.request

    from swarmsplit.runtime.zenoh_session import free_tcp_port
    from tests.conftest import wait_until

    port = free_tcp_port()
    p = cli.start("view", str(recorded_run), "--web", "--port", str(port))

    def answers() -> bool:
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=2) as r:
                return r.status == 200
        except OSError:
            return False

    assert wait_until(answers, timeout=60), "the web viewer did not come up"
    served = [q for q in _processes_naming(recorded_run / "run.rrd") if q != p.pid]
    assert served, "no viewer process holds the recording"
    os.kill(p.pid, signal.SIGTERM)
    assert p.wait(timeout=30) == 130
    assert wait_until(lambda: not [q for q in _processes_naming(recorded_run / "run.rrd") if q != p.pid], timeout=15)

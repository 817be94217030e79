"""The recording as a user reviews it: served by the rerun web viewer on loopback, opened in headless Chromium.

Needs Debian's `chromium` and the `playwright` Python package (driven with that executable: no browser
download). Where either is missing the test is skipped with the reason; `.ci/run` installs both.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import pid_alive
from tools.viewer import find_chromium, paper_panels_drawn, serve_web
from world.recording import save_paper_blueprint

pytestmark = pytest.mark.timeout(240)


@pytest.fixture
def recorded_run(tmp_path: Path) -> Path:
    out = tmp_path / "run"
    r = subprocess.run(
        [sys.executable, "-m", "tools.cli", "run", "--transport", "inproc", "--robots", "5", "--duration", "4",
         "--out", str(out), "--quiet"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    save_paper_blueprint(out / "reproduce.rbl")
    return out


def test_the_web_viewer_shows_the_three_paper_panels_of_a_recorded_run(recorded_run: Path, tmp_path: Path):
    if find_chromium() is None:
        pytest.skip("Debian's chromium is not installed (apt-get install chromium); .ci/run installs it")
    pytest.importorskip("playwright.sync_api", reason="the playwright package is not installed")
    from tools.viewer import screenshot

    shot = tmp_path / "viewer.png"
    with serve_web(recorded_run / "run.rrd", recorded_run / "reproduce.rbl") as viewer:
        title, image = screenshot(viewer.url, shot, ready=lambda im: paper_panels_drawn(im, 5))
        server_pid = viewer.pid
    assert title == "Rerun Viewer"
    assert image.std() > 10, "the screenshot is blank"
    assert paper_panels_drawn(image, 5), f"the three panels did not appear; see {shot}"
    assert not pid_alive(server_pid)


def test_the_panel_check_fails_on_a_blank_page():
    assert not paper_panels_drawn(np.full((900, 1400, 4), 255, dtype=np.uint8), 5)

"""The rerun web viewer on loopback, and screenshots of it taken with headless Chromium (Playwright).

Used by `swarmsplit view --screenshot` and by the viewer test. Chromium is Debian's (`/usr/bin/chromium`),
driven by the `playwright` package with that executable: no browser download.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
import urllib.request
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from support.zenoh_session import free_tcp_port

CHROMIUM_ARGS = [
    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
]  # fmt: skip


def rerun_command() -> list[str]:
    """The rerun CLI that came with this environment's rerun-sdk."""
    exe = Path(sys.executable).parent / "rerun"
    if exe.exists():
        return [str(exe)]
    found = shutil.which("rerun")
    return [found] if found else [sys.executable, "-m", "rerun"]


def find_chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


@dataclass(frozen=True, slots=True)
class WebViewer:
    url: str
    pid: int


def _wait_http(url: str, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while True:
        try:
            with urllib.request.urlopen(url, timeout=2) as r:
                if r.status == 200:
                    return
        except OSError:
            if time.monotonic() > deadline:
                raise TimeoutError(f"the web viewer at {url} did not answer within {timeout:g} s") from None
        time.sleep(0.2)


@contextmanager
def serve_web(*files: Path, grpc_port: int | None = None, http_port: int | None = None) -> Iterator[WebViewer]:
    """Serve recordings (and blueprints) with the rerun web viewer on 127.0.0.1; stopped by pid on exit."""
    grpc = grpc_port or free_tcp_port()
    http = http_port or free_tcp_port()
    proc = subprocess.Popen(
        [*rerun_command(), "--serve-web", "--bind", "127.0.0.1", "--port", str(grpc), "--web-viewer-port", str(http),
         *map(str, files)],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )  # fmt: skip
    try:
        _wait_http(f"http://127.0.0.1:{http}/", timeout=30)
        yield WebViewer(
            url=f"http://127.0.0.1:{http}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy", pid=proc.pid
        )
    finally:
        try:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(timeout=10)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.wait(timeout=5)


def read_png(path: Path) -> np.ndarray:
    import matplotlib.image

    return (matplotlib.image.imread(str(path)) * 255).astype(np.uint8)


def screenshot(
    url: str,
    path: Path,
    *,
    ready: Callable[[np.ndarray], bool] | None = None,
    timeout_s: float = 60.0,
    size: tuple[int, int] = (1400, 900),
    chromium: str | None = None,
    settle: bool = False,
) -> tuple[str, np.ndarray]:
    """Open `url` in headless Chromium and screenshot it once `ready(image)` holds (and, with `settle`, once
    two screenshots a second apart are identical); returns (title, image)."""
    from playwright.sync_api import sync_playwright

    exe = chromium or find_chromium()
    if exe is None:
        raise FileNotFoundError("Debian's chromium is not installed: apt-get install chromium")
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=exe, headless=True, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": size[0], "height": size[1]})
            page.goto(url)
            page.wait_for_selector("canvas", timeout=timeout_s * 1000)
            deadline = time.monotonic() + timeout_s
            previous = None
            while True:
                time.sleep(1.0)  # the viewer streams the recording in, then draws it
                page.screenshot(path=str(path))
                image = read_png(path)
                if time.monotonic() > deadline:
                    return page.title(), image
                if ready is not None and not ready(image):
                    continue
                if not settle or (previous is not None and np.array_equal(previous, image)):
                    return page.title(), image  # ready, and (if asked) no longer changing: fully loaded
                previous = image
        finally:
            browser.close()


def has_colour(region: np.ndarray, rgb: np.ndarray, tol: int = 30, min_pixels: int = 20) -> bool:
    close = np.all(np.abs(region[..., :3].astype(int) - np.asarray(rgb).astype(int)) <= tol, axis=-1)
    return int(close.sum()) >= min_pixels


def paper_panels_drawn(image: np.ndarray, robots: int) -> bool:
    """Fig. 4 on the left (robot discs), Fig. 5 top right and Fig. 6 bottom right (one line colour per robot)."""
    from world.recording import PALETTE

    h, w = image.shape[:2]
    body = image[int(0.05 * h) : int(0.95 * h)]
    bh = body.shape[0]
    left, top_right, bottom_right = body[:, : w // 2], body[: bh // 2, w // 2 :], body[bh // 2 :, w // 2 :]
    colours = PALETTE[: min(robots, len(PALETTE))]
    need = max(1, len(colours) - 1)
    return (
        has_colour(left, PALETTE[0])
        and sum(has_colour(top_right, c) for c in colours) >= need
        and sum(has_colour(bottom_right, c) for c in colours) >= need
    )

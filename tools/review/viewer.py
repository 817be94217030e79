"""The rerun web viewer on loopback, and screenshots of it taken with headless Chromium (Playwright).

Used by `swarmsplit view --screenshot` and by the viewer test. Chromium is Debian's (`/usr/bin/chromium`),
driven by the `playwright` package with that executable: no browser download.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
import urllib.request
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swarmsplit.runtime.processes import stop
from swarmsplit.runtime.zenoh_session import free_tcp_port

CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--enable-unsafe-swiftshader",
    "--use-angle=swiftshader",
]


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
        [
            *rerun_command(),
            "--serve-web",
            "--bind",
            "127.0.0.1",
            "--port",
            str(grpc),
            "--web-viewer-port",
            str(http),
            *map(str, files),
        ],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        _wait_http(f"http://127.0.0.1:{http}/", timeout=30)
        yield WebViewer(
            url=f"http://127.0.0.1:{http}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy", pid=proc.pid
        )
    finally:
        stop([proc], term_s=10.0, kill_s=5.0)


def without_robot_view(rrd: Path, robots: int, out: Path) -> Path:
    """A copy of a recording without the robots' view entities (a screenshot shows only the paper's panels; the
    viewer need not load the rest)."""
    drop = [
        f"/view/{e}"
        for i in range(robots)
        for e in (f"world/{i}/heard", f"world/{i}/leader", f"world/{i}/terms", f"c/{i}", f"leader/{i}")
    ]
    cmd = [
        *rerun_command(),
        "rrd",
        "filter",
        *(a for e in drop for a in ("--drop-entity", e)),
        str(rrd),
        "-o",
        str(out),
    ]
    subprocess.run(cmd, check=True, capture_output=True, timeout=300)
    return out


def read_png(path: Path) -> np.ndarray:
    import matplotlib.image

    return (matplotlib.image.imread(str(path)) * 255).astype(np.uint8)


@contextmanager
def open_page(
    url: str, *, size: tuple[int, int] = (1400, 900), chromium: str | None = None, timeout_s: float = 60.0
) -> Iterator[Any]:
    """A headless Chromium page on `url`, once the viewer's canvas is there (a Playwright Page)."""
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
            yield page
        finally:
            browser.close()


def shoot(page: Any, path: Path, timeout_s: float = 120.0) -> np.ndarray | None:
    """A screenshot of the page, or None when the page is too busy (loading) to take one within `timeout_s`."""
    from playwright.sync_api import TimeoutError as PageTimeout

    try:
        page.screenshot(path=str(path), timeout=timeout_s * 1000)
    except PageTimeout:
        return None
    return read_png(path)


def wait_settled(
    page: Any,
    path: Path,
    *,
    ready: Callable[[np.ndarray], bool] | None = None,
    timeout_s: float = 60.0,
    settle: bool = True,
) -> tuple[bool, np.ndarray]:
    """Screenshot `page` once a second until `ready(image)` holds and (with `settle`) the image is the same as a
    second before: the recording has streamed in and been drawn. Returns (reached, last image)."""
    deadline = time.monotonic() + timeout_s
    previous = None
    image = np.zeros((1, 1, 4), dtype=np.uint8)
    while True:
        time.sleep(1.0)  # the viewer streams the recording in, then draws it
        shot = shoot(page, path, max(1.0, deadline - time.monotonic()))
        if shot is None:  # too busy to draw a frame: still loading
            if time.monotonic() > deadline:
                return False, image
            continue
        image = shot
        if ready is None or ready(image):
            if not settle or (previous is not None and np.array_equal(previous, image)):
                return True, image
            previous = image
        if time.monotonic() > deadline:
            return False, image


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
    with open_page(url, size=size, chromium=chromium, timeout_s=timeout_s) as page:
        _reached, image = wait_settled(page, path, ready=ready, timeout_s=timeout_s, settle=settle)
        return page.title(), image


@dataclass(frozen=True, slots=True)
class ViewerTiming:
    """How the web viewer coped with a recording: seconds until it was drawn and still, and until a click on
    the timeline redrew it (None where it did not within the timeout)."""

    loaded_s: float | None
    click_s: float | None


def time_viewer(rrd: Path, png: Path, *, timeout_s: float = 300.0, extra: tuple[Path, ...] = ()) -> ViewerTiming:
    """Serve `rrd` (with blueprints `extra`), time its load in headless Chromium, then click the middle of the
    timeline and time the redraw: the check that a large recording stays interactive."""
    with serve_web(rrd, *extra) as viewer:
        t0 = time.monotonic()
        with open_page(viewer.url, timeout_s=timeout_s) as page:
            drawn = lambda im: im.std() > 10  # noqa: E731  (not a blank page)
            reached, before = wait_settled(page, png, ready=drawn, timeout_s=timeout_s)
            if not reached:
                return ViewerTiming(None, None)
            loaded = time.monotonic() - t0
            w, h = page.viewport_size["width"], page.viewport_size["height"]
            t1 = time.monotonic()
            page.mouse.click(w * 0.45, h - 14)  # the time bar along the bottom edge
            while time.monotonic() - t1 < timeout_s:
                image = shoot(page, png, timeout_s)
                if image is not None and not np.array_equal(image, before):
                    return ViewerTiming(loaded, time.monotonic() - t1)
                time.sleep(0.2)
            return ViewerTiming(loaded, None)


def has_colour(region: np.ndarray, rgb: np.ndarray, tol: int = 30, min_pixels: int = 20) -> bool:
    close = np.all(np.abs(region[..., :3].astype(int) - np.asarray(rgb).astype(int)) <= tol, axis=-1)
    return int(close.sum()) >= min_pixels


def paper_panels_drawn(image: np.ndarray, robots: int) -> bool:
    """The paper's panels as the default layout draws them (world/recording.py: paper_blueprint): Fig. 4 on the
    left (the first subgroup's colour), and down the right Fig. 5's headings (the first subgroup's lines and the
    stimulus window's band), Fig. 6's angular velocities (the first subgroup's lines) and the polarization (the
    swarm's dark line and the band)."""
    from swarmsplit.world.recording import PALETTE, STIMULUS_COLOR

    h, w = image.shape[:2]
    body = image[int(0.05 * h) : int(0.95 * h)]
    bh = body.shape[0]
    left, right = body[:, : w // 2], body[:, w // 2 :]
    headings, omega, polarization = right[: 3 * bh // 8], right[3 * bh // 8 : 6 * bh // 8], right[6 * bh // 8 :]
    return (
        has_colour(left, PALETTE[0])
        and has_colour(headings, PALETTE[0])
        and has_colour(headings, STIMULUS_COLOR)
        and has_colour(omega, PALETTE[0])
        and has_colour(polarization, [34, 34, 34])
        and has_colour(polarization, STIMULUS_COLOR)
    )


# --------------------------------------------------------------------------- what `swarmsplit view` opens


@dataclass(frozen=True, slots=True)
class Viewing:
    """What the viewer opens for some run directories: one recording (a run's, or several runs side by side
    in a recording made in `tmp`), the blueprints beside it, the time of the last tick and the robot count."""

    rrd: Path
    extra: tuple[Path, ...]
    end_s: float | None
    robots: int
    warnings: tuple[str, ...] = ()  # what the recording lacks (a run or a file cut short)


def recording_warnings(rrd: Path, s: Any) -> list[str]:
    """What a run's recording lacks, from its summary: the run was interrupted, or the file is shorter than the
    run wrote it (copied or cut short since)."""
    out = []
    if s is None:
        return ["no summary.json beside the recording: whether it holds the whole run is not known"]
    if not s.completed:
        out.append(
            f"the run stopped at {s.duration_s:.1f} s of {s.duration_requested_s:g} s ({s.reason}): the "
            "recording ends there"
        )
    written = (s.outputs or {}).get("recording_bytes")
    size = rrd.stat().st_size if rrd.exists() else 0
    if written and size < written:
        out.append(
            f"{rrd} is {size / 1e6:.1f} MB of the {written / 1e6:.1f} MB the run wrote: the file is cut "
            "short, and the viewer shows only its first part"
        )
    return out


def is_recording(rrd: Path) -> bool:
    """Whether the file begins as rerun's .rrd files do (b"RRF" and the format's version)."""
    try:
        with rrd.open("rb") as f:
            return rrd.is_file() and f.read(3) == b"RRF"
    except OSError:
        return False


def viewing(dirs: list[Path], tmp: Path, *, blueprint: Path | None = None) -> Viewing:
    """The recording of one run (a directory or an .rrd file), or of several runs side by side replayed from
    their trajectories, with `blueprint` (an .rbl) or the default layout; ConfigError for a run without a
    recording."""
    from swarmsplit.runtime.typed_toml import ConfigError
    from swarmsplit.world.summary import read_summary

    def summary(d: Path) -> Any:
        try:
            return read_summary(d)
        except (OSError, ValueError):
            return None

    runs = [d if d.is_dir() else d.parent for d in dirs]
    found = [s for s in map(summary, runs) if s is not None]
    robots = found[0].robots if found else 1
    if len(dirs) > 1:
        from swarmsplit.tools.review.compare import compare_recording

        end = max((s.duration_s for s in found), default=None)
        extra = (blueprint,) if blueprint else ()
        return Viewing(compare_recording(list(dirs), tmp / "compare.rrd"), extra, end, robots)
    rrd = dirs[0] / "run.rrd" if dirs[0].is_dir() else dirs[0]
    if not rrd.exists():
        raise ConfigError(f"{rrd}: no recording (was the run made with --no-record?)")
    if not is_recording(rrd):
        raise ConfigError(f"{rrd}: not a rerun recording (a run's directory or its run.rrd)")
    own = rrd.parent / "reproduce.rbl"
    extra = (blueprint,) if blueprint else (own,) if own.exists() else ()
    s = summary(rrd.parent)
    return Viewing(rrd, extra, s.duration_s if s else None, robots, tuple(recording_warnings(rrd, s)))


def viewer_command(v: Viewing, *, web: bool, port: int) -> list[str]:
    """The rerun viewer's command line for a Viewing: a native window, or the web viewer on 127.0.0.1:port."""
    cmd = rerun_command()
    if web:
        cmd += ["--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(port)]
    return [*cmd, str(v.rrd), *map(str, v.extra)]


def screenshot_runs(v: Viewing, png: Path, tmp: Path) -> bool:
    """The web viewer on loopback, its time cursor at the run's end (every trail drawn), screenshot by headless
    Chromium into `png`; whether the paper's three panels were all drawn. ConfigError naming what to install
    when the browser or playwright is missing."""
    import importlib.util

    from swarmsplit.runtime.typed_toml import ConfigError
    from swarmsplit.world.recording import save_paper_blueprint

    if importlib.util.find_spec("playwright") is None:
        raise ConfigError('--screenshot drives a browser with playwright: pip install -e ".[view]"')
    if find_chromium() is None:
        raise ConfigError("--screenshot needs Debian's chromium: apt-get install chromium")
    rrd, extra = v.rrd, list(v.extra)
    if rrd.name != "compare.rrd":  # one run: the paper's three panels, whatever the recording's blueprint
        extra = [tmp / "paper.rbl"]
        save_paper_blueprint(extra[0])
        rrd = without_robot_view(rrd, v.robots, tmp / "paper.rrd")
    with serve_web(rrd, *extra) as viewer:
        url = viewer.url + (f"#when=sim_time@{max(0.0, v.end_s - 0.01):.3f}s" if v.end_s else "")
        # settled: drawn and unchanged a second later, so the whole recording has streamed in
        ready = lambda im: paper_panels_drawn(im, v.robots)  # noqa: E731
        _title, image = screenshot(url, png, ready=ready, timeout_s=120.0, settle=True)
    return paper_panels_drawn(image, v.robots)

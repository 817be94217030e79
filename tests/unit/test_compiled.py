"""The compiled robot (mypyc's modules, setup.py) and the interpreted one are the same robot: stepped on the same
recorded Rx streams, of every preset on every channel, they answer with the same bytes, Tx and View alike."""

from __future__ import annotations

import importlib.machinery
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PRESETS = ("paper", "calibrated", "announced", "robust")
LOSSY = {"channel.loss": 0.2, "channel.latency_ms": 64.0, "channel.jitter_ms": 40.0}
STREAMS = {"clean": (None, {}), "lossy": (None, LOSSY), "real_board": ("real_board", {})}
TICKS = 200

# replays every stream through fresh robots and prints one digest per (preset, stream) of all they answered
REPLAY = """
import hashlib, json, pickle, sys
import swarmsplit.agents.controller as c
from swarmsplit.agents.interface import controller_factory
from swarmsplit.agents.process import Agent
streams = pickle.load(open(sys.argv[1], "rb"))
out = {"compiled": c.__file__.endswith(tuple(__import__("importlib").machinery.EXTENSION_SUFFIXES))}
for (preset, name), frames in sorted(streams.items()):
    make = controller_factory("pairing", preset)
    robots = {i: Agent(i, make(i)) for i in frames[0]}
    h = hashlib.sha256()
    for frame in frames:
        for i, data in sorted(frame.items()):
            h.update(robots[i].handle(data) or b"")
            view = robots[i].take_view()
            h.update(repr(view).encode())
    out[f"{preset}-{name}"] = h.hexdigest()
print(json.dumps(out))
"""


def _record(preset: str, scenario: str | None, overrides: dict) -> list[dict[int, bytes]]:
    """The Rx bytes each robot received, tick by tick, in an in-process run with the robots' views asked."""
    from swarmsplit.agents.interface import controller_factory
    from swarmsplit.agents.process import Agent
    from swarmsplit.world.links import InprocLink
    from swarmsplit.world.loop import Lockstep, run
    from swarmsplit.world.scenario import load_scenario
    from swarmsplit.world.sim import World

    sc = load_scenario(
        scenario, {"run.duration_s": TICKS * 0.064, "stimulus.t_on": 4.0, "stimulus.t_off": 10.0, **overrides}
    )
    world = World(sc)
    world.view_robots = frozenset(range(world.n))
    frames: list[dict[int, bytes]] = []

    class Recording(InprocLink):
        def exchange(self, tick, rx, timeout_s):
            frames.append(rx.encode())
            return super().exchange(tick, rx, timeout_s)

    make = controller_factory("pairing", preset)
    assert run(world, Recording({i: Agent(i, make(i)) for i in range(world.n)}, wire=True), Lockstep(1.0)).completed
    return frames


def _pure_copy(where: Path) -> Path:
    """The project's Python sources without its mypyc modules (the C library of runtime/ kept: the interpreted
    robot calls it too), laid out as installed: every folder under swarmsplit/."""
    shutil.copytree(ROOT / "swarmsplit", where / "swarmsplit", ignore=shutil.ignore_patterns("__pycache__", "*.so"))
    for package in ("agents", "bus_schema", "runtime", "world", "tools"):
        shutil.copytree(ROOT / package, where / "swarmsplit" / package, ignore=shutil.ignore_patterns("__pycache__"))
    for so in where.rglob("*"):
        if so.suffix == ".so" and not so.name.startswith("_detmath"):
            so.unlink()
    return where


def test_the_compiled_and_the_interpreted_robot_answer_every_stream_with_the_same_bytes(tmp_path):
    import swarmsplit.agents.controller as compiled

    if not compiled.__file__.endswith(tuple(importlib.machinery.EXTENSION_SUFFIXES)):
        pytest.skip("this build is interpreted (SWARMSPLIT_PURE=1): nothing compiled to compare")
    import pickle

    streams = {(p, name): _record(p, sc, over) for p in PRESETS for name, (sc, over) in STREAMS.items()}
    data = tmp_path / "streams.pkl"
    data.write_bytes(pickle.dumps(streams))
    results = {}
    for form, path in (("compiled", ROOT), ("interpreted", _pure_copy(tmp_path / "pure"))):
        r = subprocess.run(
            [sys.executable, "-c", REPLAY, str(data)],
            capture_output=True,
            text=True,
            timeout=240,
            cwd=path,
            env={"PYTHONPATH": str(path), "PATH": "/usr/bin:/bin"},
        )
        assert r.returncode == 0, r.stderr[-3000:]
        results[form] = json.loads(r.stdout)
    assert results["compiled"].pop("compiled") and not results["interpreted"].pop("compiled")
    assert results["compiled"] == results["interpreted"]
    assert len(results["compiled"]) == len(PRESETS) * len(STREAMS)


def test_a_compiled_module_whose_source_changed_is_refused_with_the_rebuild_command(tmp_path):
    import hashlib

    from swarmsplit.bus_schema._build import refuse_stale

    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / f"mod{importlib.machinery.EXTENSION_SUFFIXES[0]}").write_bytes(b"")
    (pkg / "mod.py").write_text("x = 1\n")
    (pkg / "_compiled.json").write_text(json.dumps({"mod": hashlib.sha256(b"x = 1\n").hexdigest()}))
    refuse_stale(pkg, ("mod",))  # as compiled: fine
    (pkg / "mod.py").write_text("x = 2\n")  # edited after the build
    with pytest.raises(ImportError, match=r"pkg/mod: compiled from another source .* rebuild it: pip install"):
        refuse_stale(pkg, ("mod",))
    (pkg / "_compiled.json").unlink()  # a compiled module with no record of its source
    with pytest.raises(ImportError, match="compiled from another source"):
        refuse_stale(pkg, ("mod",))

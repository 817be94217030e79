"""`swarmsplit view A B ...`: several runs side by side on one timeline, in one recording made for the purpose.

Each run is replayed from its own outputs (trajectory.npz: true poses, angular velocities, groups, pairing;
summary.json: the stimulus) into one recording, under runs/<name>/, with the paper's three panels repeated
for each run in one row: the same seed on a clean and on a lossy channel, tick against tick.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from swarmsplit.runtime.typed_toml import ConfigError
from swarmsplit.world.metrics import polarization
from swarmsplit.world.recording import APP_ID, Recorder, trajectories_view
from swarmsplit.world.summary import RunSummary, read_summary


class ReplayedWorld:
    """A finished run, tick by tick, with the members the recorder reads of a live World."""

    def __init__(self, run_dir: Path) -> None:
        try:
            traj = np.load(run_dir / "trajectory.npz")
            self.summary = read_summary(run_dir)
        except FileNotFoundError as exc:
            raise ConfigError(f"swarmsplit view: {run_dir}: not a run directory ({exc.filename} missing)") from None
        self.history_pose, self.history_omega = traj["pose"], traj["omega"]
        self._labels, self._partner, self._t = traj["labels"], traj["partner"], traj["t"]
        self.n = self.history_pose.shape[1]
        self.dt = float(self.summary.dt)
        self.platform = run_platform(self.summary)
        self.stimulated = self.summary.stimulated
        win = self.summary.stimulus_window or {}
        self._window = (win.get("t_on", np.inf), win.get("t_off", np.inf))
        self.stimulus_vectors = np.asarray(win.get("world_vectors") or [[1.0, 0.0]], dtype=float)
        self.channel = SimpleNamespace(counters=SimpleNamespace(sent=0, dropped=0))
        self.counters = SimpleNamespace(missed_commands=0)
        self.tick = 0

    @property
    def ticks(self) -> int:
        return len(self.history_pose) - 1

    @property
    def done(self) -> bool:
        return self.tick >= self.ticks

    @property
    def t(self) -> float:
        return float(self._t[self.tick])

    @property
    def pose(self) -> np.ndarray:
        return self.history_pose[self.tick]

    def labels(self) -> np.ndarray:
        return self._labels[self.tick]

    def partners(self) -> list[int]:
        return self._partner[self.tick - 1].tolist() if self.tick else [-1] * self.n

    def stimulus_active(self) -> bool:
        return self._window[0] <= self.t + 1e-9 < self._window[1]

    def polarization(self) -> float:
        return polarization(self.pose[:, 2])


def compare_recording(run_dirs: list[Path], out: Path) -> Path:
    """Write `out` (.rrd): every run of `run_dirs` under runs/<name>/, the paper's panels side by side."""
    names = _names(run_dirs)
    columns = [
        rrb.Vertical(
            trajectories_view(f"{name}: trajectories (Fig. 4)", f"runs/{name}/world"),
            rrb.TimeSeriesView(name=f"{name}: headings (Fig. 5)", origin=f"runs/{name}/series/heading"),
            rrb.TimeSeriesView(name=f"{name}: angular velocity (Fig. 6)", origin=f"runs/{name}/series/omega"),
            row_shares=[3, 2, 2],
        )
        for name in names
    ]
    stream = rr.RecordingStream(APP_ID, recording_id="compare-" + "-".join(names))
    stream.save(str(out), default_blueprint=rrb.Blueprint(rrb.Horizontal(*columns), collapse_panels=True))
    for name, run_dir in zip(names, run_dirs, strict=True):
        world = ReplayedWorld(run_dir)
        recorder = Recorder(None, run_id=name, world=world, stream=stream, prefix=f"runs/{name}")  # logs tick 0
        while not world.done:
            world.tick += 1
            recorder.log(world)
        recorder.flush()
    stream.flush()
    stream.disconnect()
    return out


def _names(run_dirs: list[Path]) -> list[str]:
    """Each run's directory name, made unique and fit for an entity path."""
    out: list[str] = []
    for d in run_dirs:
        base = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in d.resolve().name) or "run"
        name, k = base, 2
        while name in out:
            name, k = f"{base}_{k}", k + 1
        out.append(name)
    return out


def run_platform(summary: RunSummary) -> Any:
    """The platform a finished run was made with (its scenario's), for drawing its robots."""
    from swarmsplit.runtime.typed_toml import from_dict
    from swarmsplit.world.scenario import PlatformSection

    return from_dict(PlatformSection, (summary.scenario_config or {}).get("platform") or {}, "platform")

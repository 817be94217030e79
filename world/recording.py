"""The rerun recording of a run: an output of the world, never part of the control loop.

Entity paths, on the `sim_time` timeline:

    world/robots            discs coloured by subgroup, labelled with robot ids
    world/headings          heading arrows
    world/pairing           links i -> l_i
    world/stimulus          stimulus vectors on the stimulated robots
    world/trajectories/<i>  the path so far (paper Fig. 4)
    series/heading/<i>      headings (Fig. 5), one panel for all robots
    series/omega/<i>        angular velocities (Fig. 6), one panel for all robots
    series/flock/*          polarization and group count
    series/comms/*          channel counters and missed commands
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from world.sim import World

APP_ID = "swarmsplit"
FLUSH_EVERY = 16  # ticks of series buffered before one columnar send (about 1 s of sim time)
TRAIL_EVERY = 4  # trajectory sample every this many ticks

PALETTE = np.array(
    [
        [31, 119, 180],
        [255, 127, 14],
        [44, 160, 44],
        [214, 39, 40],
        [148, 103, 189],
        [140, 86, 75],
        [227, 119, 194],
        [127, 127, 127],
        [188, 189, 34],
        [23, 190, 207],
    ],
    dtype=np.uint8,
)


def blueprint() -> rrb.Blueprint:
    """The paper's three panels (Fig. 4-6) beside flock and channel counters."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(name="Trajectories (Fig. 4)", origin="world"),
            rrb.Vertical(
                rrb.TimeSeriesView(name="Headings (Fig. 5)", origin="series/heading"),
                rrb.TimeSeriesView(name="Angular velocity (Fig. 6)", origin="series/omega"),
                rrb.TimeSeriesView(name="Flock", origin="series/flock"),
                rrb.TimeSeriesView(name="Comms", origin="series/comms"),
                rrb.TextLogView(name="Events", origin="events"),
                row_shares=[3, 3, 2, 2, 1],
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def paper_blueprint() -> rrb.Blueprint:
    """Just the paper's three panels: trajectories (Fig. 4), headings (Fig. 5), angular velocities (Fig. 6)."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(name="Fig. 4: trajectories", origin="world"),
            rrb.Vertical(
                rrb.TimeSeriesView(name="Fig. 5: headings", origin="series/heading"),
                rrb.TimeSeriesView(name="Fig. 6: angular velocity", origin="series/omega"),
            ),
            column_shares=[1, 1],
        ),
        collapse_panels=True,
    )


def save_paper_blueprint(path: str | Path) -> None:
    """Write the three-panel blueprint as an .rbl file (`rerun run.rrd reproduce.rbl`)."""
    paper_blueprint().save(APP_ID, str(path))


def group_colors(labels: np.ndarray) -> np.ndarray:
    """One palette colour per group, stable by the group's smallest member id."""
    uniq = {lab: n for n, lab in enumerate(sorted(set(labels.tolist())))}
    return PALETTE[[uniq[lab] % len(PALETTE) for lab in labels.tolist()]]


class Recorder:
    """Streams a run into `path` (.rrd) as it happens, so a partial file stays loadable."""

    def __init__(self, path: str | Path, *, run_id: str, world: World) -> None:
        self.path = Path(path)
        self.rec = rr.RecordingStream(APP_ID, recording_id=run_id)
        self.rec.save(str(self.path), default_blueprint=blueprint())
        self.n = world.n
        self.radius = world.platform.robot_radius_m
        self._series_t: list[float] = []
        self._series: dict[str, list[float]] = {}
        self._trail: list[list[np.ndarray]] = [[] for _ in range(self.n)]
        ids = [str(i) for i in range(self.n)]
        for i in range(self.n):
            color = PALETTE[i % len(PALETTE)]
            self.rec.log(f"series/heading/{i}", rr.SeriesLines(colors=[color], names=[f"robot {i}"]), static=True)
            self.rec.log(f"series/omega/{i}", rr.SeriesLines(colors=[color], names=[f"robot {i}"]), static=True)
        self._labels = ids
        self._last_heading = world.pose[:, 2].copy()
        self.log(world)

    def _buffer(self, path: str, value: float) -> None:
        self._series.setdefault(path, []).append(float(value))

    def log(self, world: World) -> None:
        """Log the world's current tick."""
        rec = self.rec
        rec.set_time("sim_time", duration=world.t)
        xy = world.pose[:, :2]
        th = world.pose[:, 2]
        labels = world.labels()
        rec.log("world/robots", rr.Points2D(xy, radii=self.radius, colors=group_colors(labels), labels=self._labels))
        rec.log("world/headings", rr.Arrows2D(origins=xy, vectors=0.05 * np.column_stack([np.cos(th), np.sin(th)])))
        partners = world.partners()
        links = [[xy[i], xy[p]] for i, p in enumerate(partners) if 0 <= p < self.n and p != i]
        rec.log("world/pairing", rr.LineStrips2D(links, colors=[[255, 215, 0]], radii=0.002))
        if world.stimulated is not None and world.stimulus_active():
            vec = world.stimulus_vectors
            vec = 0.1 * vec / np.linalg.norm(vec, axis=1, keepdims=True)
            rec.log("world/stimulus", rr.Arrows2D(origins=xy[world.stimulated], vectors=vec, colors=[[220, 20, 60]]))
        else:
            rec.log("world/stimulus", rr.Clear(recursive=False))
        if world.tick % TRAIL_EVERY == 0:
            for i in range(self.n):
                self._trail[i].append(xy[i].copy())
        if world.tick % FLUSH_EVERY == 0 or world.done:
            for i in range(self.n):
                strip = self._trail[i] + [xy[i]]
                color = PALETTE[i % len(PALETTE)]
                rec.log(f"world/trajectories/{i}", rr.LineStrips2D([strip], colors=[color], radii=0.0015))

        self._series_t.append(world.t)
        for i in range(self.n):
            # a wrapped heading that jumps across +-pi is logged as NaN: a gap in the line, not a vertical stroke
            jump = abs(th[i] - self._last_heading[i]) > np.pi
            self._buffer(f"series/heading/{i}", np.nan if jump else th[i])
            self._buffer(f"series/omega/{i}", world.history_omega[world.tick - 1, i] if world.tick else 0.0)
        self._buffer("series/flock/polarization", world.polarization())
        self._buffer("series/flock/groups", len(set(labels.tolist())))
        c = world.channel.counters
        self._buffer("series/comms/sent", c.sent)
        self._buffer("series/comms/dropped", c.dropped)
        self._buffer("series/comms/missed_commands", world.counters.missed_commands)
        self._last_heading = th.copy()
        if len(self._series_t) >= FLUSH_EVERY or world.done:
            self.flush_series()

    def log_event(self, t: float, text: str, level: str = "WARN") -> None:
        """A line in the recording's `events` log (robots leaving, joining, ...)."""
        self.rec.set_time("sim_time", duration=t)
        self.rec.log("events", rr.TextLog(text, level=level))

    def flush_series(self) -> None:
        if not self._series_t:
            return
        times = rr.TimeColumn("sim_time", duration=np.asarray(self._series_t))
        for path, values in self._series.items():
            self.rec.send_columns(path, indexes=[times], columns=rr.Scalars.columns(scalars=np.asarray(values)))
        self._series_t = []
        self._series = {}

    def close(self) -> None:
        self.flush_series()
        self.rec.flush()
        self.rec.disconnect()

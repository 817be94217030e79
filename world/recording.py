"""The rerun recording of a run: an output of the world, never part of the control loop.

Every entity is one for the whole swarm (an instance per robot), sent in columns every FLUSH_EVERY ticks (or
FLUSH_WALL_S of wall time, so that a slow or realtime run's file grows as it goes), so
that the recording's size and cost grow with robots x ticks and the viewer has a handful of entities at any
swarm size. On the `sim_time` timeline:

    world/robots            discs coloured by subgroup, labelled with robot ids
    world/headings          heading arrows
    world/pairing           arrows i -> l_i
    world/stimulus          stimulus vectors on the stimulated robots, during the stimulus
    world/trails            every robot's position every TRAIL_EVERY ticks; the blueprint shows all of it up to
                            the time cursor: the paths so far (paper Fig. 4)
    world/axes              the arena's frame, its ticks in metres and a scale bar (the world's extent at the end)
    series/heading          headings in degrees (Fig. 5), a line per robot
    series/omega            angular velocities (Fig. 6), a line per robot
    series/*/stimulus       a band along the top of each panel while the stimulus is on
    series/flock/*          polarization and group count
    (at the end of the run, the lines and trails are coloured by the robot's final subgroup, as the figures are)
    series/comms/*          channel counters and missed commands
    events                  robots leaving and joining

With the robots' view (`robot_view=True`), each robot's own View (what it perceived and decided, bus_schema)
as it sent it, placed at the robot's true pose at that tick:

    view/world/<i>/heard    where robot i perceives each neighbour (its measured range and bearing)
    view/world/<i>/leader   an arrow to the leader it follows
    view/world/<i>/terms    h, p, d, s and a of eq. 9 as arrows: blue, green, red, crimson, black
    view/c/<i>              its intensity, log10 (an announcement is 3 and more)
    view/leader/<i>         the id it follows, -1 none
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from swarmsplit.bus_schema.messages import View
from swarmsplit.bus_schema.rx_batch import ViewColumns
from swarmsplit.world.sim import World

APP_ID = "swarmsplit"
FLUSH_EVERY = 128  # ticks buffered before one columnar send: every send costs its schema again (about 1.3 kB)
FLUSH_WALL_S = 1.0  # ... or this much wall time, whichever comes first
TRAIL_EVERY = 4  # trail sample every this many recorded frames
ROBOT_VIEW_AUTO_MAX = 20  # the robots' view is on by default up to this many robots
# level of detail by swarm size (docs/recording.md): what a viewer can draw, not what the world computes
ROBOTS_PER_FRAME = 100  # above this many robots, a frame every ceil(N / 100) ticks: about as many robot-frames
SERIES_ROBOTS_MAX = 50  # a line per robot in Fig. 5-6 for at most this many robots, spread over the ids
# the rerun 2D view draws y down (an image's convention); the world and the figures have it up: every spatial
# entity lives under a frame that flips y, so a robot turning counter-clockwise is drawn turning so
Y_UP = rr.Transform3D(mat3x3=[[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]])
TRAIL_RADIUS_M = 0.003  # the paths of Fig. 4, drawn so that they read at the arena's scale
AXES_MARGIN_M = 0.1  # the arena's frame this far around the swarm's extent
STIMULUS_COLOR = [244, 197, 66]  # the stimulus window's band (the figures' shading)
STIMULUS_BANDS = {"heading": 190.0, "flock/polarization": 1.03}  # the panels that draw it, at their top (deg; 1)
TERM_COLORS = np.array([[31, 119, 180], [44, 160, 44], [214, 39, 40], [220, 20, 60], [0, 0, 0]], dtype=np.uint8)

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

_ALL_SO_FAR = rrb.VisibleTimeRange(
    "sim_time", start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.cursor_relative()
)


# the series views show the whole run, not a window that scrolls with the time cursor
_WHOLE_RUN = rrb.archetypes.TimeAxis(
    view_range=rr.encodings.TimeRange(start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite())
)


def series_view(
    name: str, origin: str, *, legend: bool = False, y: tuple[float, float] | None = None
) -> rrb.TimeSeriesView:
    """A time-series panel over the whole run (a legend only where its lines are few: it would cover a robot's)."""
    return rrb.TimeSeriesView(
        name=name,
        origin=origin,
        axis_x=_WHOLE_RUN,
        axis_y=rrb.ScalarAxis(range=y) if y else None,
        plot_legend=rrb.PlotLegend(corner=rrb.Corner2D.RightBottom, visible=legend),
    )


def trajectories_view(name: str, origin: str = "world") -> rrb.Spatial2DView:
    """The world view with the trails drawn from the start up to the time cursor, y up (the view's space is the
    parent of `origin`, so that the frame's flip `Y_UP` applies)."""
    parent = "/" + origin.rpartition("/")[0]
    return rrb.Spatial2DView(
        name=name,
        origin=parent,
        contents=[f"+ /{origin}/**"],
        overrides={f"{origin}/trails": rrb.VisibleTimeRanges([_ALL_SO_FAR])},
    )


def level_of_detail(robots: int) -> tuple[int, np.ndarray]:
    """Record a frame of the swarm every this many ticks, and the robots whose headings and angular velocities
    get a line (docs/recording.md): the recording grows with what a viewer can draw."""
    every = max(1, -(-robots // ROBOTS_PER_FRAME))
    lines = np.unique(np.linspace(0, robots - 1, min(robots, SERIES_ROBOTS_MAX)).round().astype(np.int64))
    return every, lines


def blueprint(*, robot_view: bool = False, prefix: str = "") -> rrb.Blueprint:
    """The paper's three panels (Fig. 4-6) beside flock and channel counters, and the robots' view."""
    return rrb.Blueprint(layout(robot_view=robot_view, prefix=prefix), collapse_panels=True)


def layout(*, robot_view: bool = False, prefix: str = "", name: str = "") -> rrb.Container:
    """The layout of one run (under `prefix/` when several runs share a recording, `swarmsplit view A B`)."""
    p = f"{prefix}/" if prefix else ""
    title = f"{name}: " if name else ""
    series = rrb.Vertical(
        series_view(
            f"{title}Headings, degrees (Fig. 5): colour = final subgroup", f"{p}series/heading", y=(-185.0, 195.0)
        ),
        series_view(f"{title}Angular velocity, rad/s (Fig. 6)", f"{p}series/omega"),
        series_view(f"{title}Polarization", f"{p}series/flock/polarization", legend=True, y=(0.0, 1.05)),
        rrb.Horizontal(
            series_view(f"{title}Groups", f"{p}series/flock/groups"),
            series_view(f"{title}Comms", f"{p}series/comms", legend=True),
        ),
        rrb.TextLogView(name=f"{title}Events", origin=f"{p}events"),
        row_shares=[3, 3, 2, 2, 1],
    )
    views: list[Any] = [trajectories_view(f"{title}Trajectories (Fig. 4)", f"{p}world" if p else "world"), series]
    if robot_view:
        views.append(
            rrb.Vertical(
                rrb.Spatial2DView(
                    name=f"{title}What each robot perceives",
                    origin=f"/{p}",
                    contents=[f"+ /{p}world/robots", f"+ /{p}view/world/**"],
                ),
                series_view(f"{title}Intensity c (log10)", f"{p}view/c"),
                series_view(f"{title}Leader", f"{p}view/leader"),
                row_shares=[3, 2, 2],
            )
        )
    return rrb.Horizontal(*views, column_shares=[3, 2, 2][: len(views)])


def paper_blueprint(prefix: str = "") -> rrb.Blueprint:
    """The paper's three panels, trajectories (Fig. 4), headings (Fig. 5), angular velocities (Fig. 6), and the
    polarization."""
    p = f"{prefix}/" if prefix else ""
    return rrb.Blueprint(
        rrb.Horizontal(
            trajectories_view("Fig. 4: trajectories", f"{p}world"),
            rrb.Vertical(
                series_view("Fig. 5: headings, degrees", f"{p}series/heading", y=(-185.0, 195.0)),
                series_view("Fig. 6: angular velocity, rad/s", f"{p}series/omega"),
                series_view("Polarization", f"{p}series/flock/polarization", legend=True, y=(0.0, 1.05)),
                row_shares=[3, 3, 2],
            ),
            column_shares=[1, 1],
        ),
        collapse_panels=True,
    )


def save_paper_blueprint(path: str | Path) -> None:
    """Write the three-panel blueprint as an .rbl file (`rerun run.rrd reproduce.rbl`)."""
    paper_blueprint().save(APP_ID, str(path))


def group_index(labels: np.ndarray) -> np.ndarray:
    """Each robot's group as 0, 1, ... in the order of the groups' smallest member ids (as the figures number them)."""
    uniq = {lab: n for n, lab in enumerate(sorted(set(labels.tolist())))}
    return np.array([uniq[lab] for lab in labels.tolist()], dtype=np.int64)


def group_colors(labels: np.ndarray) -> np.ndarray:
    """One palette colour per group, stable by the group's smallest member id."""
    return PALETTE[group_index(labels) % len(PALETTE)]


def nice_step(extent_m: float) -> float:
    """A tick spacing of 1, 2 or 5 times a power of ten that gives the arena about 4-8 ticks."""
    raw = max(extent_m, 1e-3) / 5.0
    power = 10.0 ** np.floor(np.log10(raw))
    return float(min((m * power for m in (1.0, 2.0, 5.0, 10.0)), key=lambda s: abs(s - raw)))


class _Prefixed:
    """A recording stream whose every entity path is under `prefix/` (several runs in one recording)."""

    def __init__(self, rec: rr.RecordingStream, prefix: str) -> None:
        self._rec, self._prefix = rec, prefix.rstrip("/") + "/"

    def log(self, path: str, *args: Any, **kw: Any) -> None:
        self._rec.log(self._prefix + path, *args, **kw)

    def send_columns(self, path: str, *args: Any, **kw: Any) -> None:
        self._rec.send_columns(self._prefix + path, *args, **kw)

    def set_time(self, *args: Any, **kw: Any) -> None:
        self._rec.set_time(*args, **kw)

    def flush(self) -> None:
        self._rec.flush()

    def disconnect(self) -> None:
        pass  # the stream is its owner's


class Recorder:
    """Streams a run into `path` (.rrd) as it happens, so a partial file stays loadable; or, given `stream`
    and `prefix`, into a recording of several runs (`swarmsplit view A B`)."""

    def __init__(
        self,
        path: str | Path | None,
        *,
        run_id: str,
        world: World,
        robot_view: bool = False,
        stream: rr.RecordingStream | None = None,
        prefix: str = "",
    ) -> None:
        if stream is None:
            self.rec: Any = rr.RecordingStream(APP_ID, recording_id=run_id)
            self.rec.save(str(path), default_blueprint=blueprint(robot_view=robot_view))
        else:
            self.rec = _Prefixed(stream, prefix) if prefix else stream
        self.n = world.n
        self.robot_view = robot_view
        self.every, self.lines = level_of_detail(self.n)
        self._frames = 0  # frames recorded so far (a trail point every TRAIL_EVERY of them)
        robot_colors = PALETTE[np.arange(self.n) % len(PALETTE)]
        names = [f"robot {i}" for i in self.lines.tolist()]
        rec = self.rec
        ids = [str(i) for i in range(self.n)]
        rec.log("world", Y_UP, static=True)
        if robot_view:
            rec.log("view/world", Y_UP, static=True)
        rec.log("world/robots", rr.Points2D.from_fields(radii=world.platform.body_radius_m, labels=ids), static=True)
        rec.log("world/trails", rr.Points2D.from_fields(radii=TRAIL_RADIUS_M, colors=robot_colors), static=True)
        rec.log("world/pairing", rr.Arrows2D.from_fields(colors=[[255, 215, 0]], radii=0.002), static=True)
        rec.log("world/stimulus", rr.Arrows2D.from_fields(colors=[[220, 20, 60]]), static=True)
        for kind in ("heading", "omega"):
            rec.log(f"series/{kind}", rr.SeriesLines(colors=robot_colors[self.lines], names=names), static=True)
        for kind in STIMULUS_BANDS:
            rec.log(
                f"series/{kind}/stimulus",
                rr.SeriesLines(colors=[STIMULUS_COLOR], widths=[6.0], names=["stimulus"]),
                static=True,
            )
        rec.log("series/flock/polarization", rr.SeriesLines(colors=[[34, 34, 34]], names=["the swarm"]), static=True)
        self._log_axes(world.pose[:, :2], world.pose[:, :2])
        self._reset_buffers()
        self._last_heading = world.pose[self.lines, 2].copy()
        self._views: list[ViewColumns] = []  # buffered, with their count of rows
        self._view_rows = 0
        self._styled: set[int] = set()  # robots whose view entities have their static style logged
        self.log(world)

    def _reset_buffers(self) -> None:
        self._flushed_at = time.monotonic()
        self._t: list[float] = []
        self._xy: list[np.ndarray] = []
        self._colors: list[np.ndarray] = []
        self._arrows: list[np.ndarray] = []
        self._links: list[tuple[np.ndarray, np.ndarray]] = []
        self._stim: list[tuple[np.ndarray, np.ndarray]] = []
        self._trail_t: list[float] = []
        self._trail: list[np.ndarray] = []
        self._heading: list[np.ndarray] = []
        self._omega: list[np.ndarray] = []
        self._stim_on: list[bool] = []
        self._scalars: dict[str, list[float]] = {}

    def log(self, world: World) -> None:
        """Buffer the world's current tick (every `every` ticks, and the last); send every FLUSH_EVERY frames or
        FLUSH_WALL_S."""
        if world.tick % self.every and not world.done:
            return
        self._frames += 1
        xy, th = world.pose[:, :2].copy(), world.pose[:, 2].copy()
        labels = world.labels()
        self._t.append(world.t)
        self._xy.append(xy)
        self._colors.append(group_colors(labels))
        self._arrows.append(0.05 * np.column_stack([np.cos(th), np.sin(th)]))
        partners = np.asarray(world.partners())
        pairs = (partners >= 0) & (partners < self.n) & (partners != np.arange(self.n))
        self._links.append((xy[pairs], xy[partners[pairs]] - xy[pairs]))  # an arrow i -> l_i
        if world.stimulated is not None and world.stimulus_active():
            vec = world.stimulus_vectors
            self._stim.append((xy[world.stimulated], 0.1 * vec / np.linalg.norm(vec, axis=1, keepdims=True)))
        else:
            self._stim.append((np.empty((0, 2)), np.empty((0, 2))))
        if (self._frames - 1) % TRAIL_EVERY == 0:
            self._trail_t.append(world.t)
            self._trail.append(xy)
        # in degrees, as Fig. 5; a wrapped heading that jumps across +-180 is logged as NaN: a gap in the line,
        # not a vertical stroke
        th_lines = th[self.lines]
        jump = np.abs(th_lines - self._last_heading) > np.pi
        self._heading.append(np.where(jump, np.nan, np.degrees(th_lines)))
        self._last_heading = th_lines
        self._stim_on.append(bool(world.stimulus_active()))
        omega = world.history_omega[world.tick - 1] if world.tick else np.zeros(self.n)
        self._omega.append(omega[self.lines])
        c = world.channel.counters
        for key, value in (
            ("flock/polarization", world.polarization()),
            ("flock/groups", len(set(labels.tolist()))),
            ("comms/sent", c.sent),
            ("comms/dropped", c.dropped),
            ("comms/missed_commands", world.counters.missed_commands),
        ):
            self._scalars.setdefault(key, []).append(float(value))
        if len(self._t) >= FLUSH_EVERY or world.done or time.monotonic() - self._flushed_at >= FLUSH_WALL_S:
            self.flush()

    def log_views(self, views: Sequence[View | ViewColumns], world: World) -> None:
        """The robots' Views that came in (messages, or the batched controllers' columns): each at its own tick,
        placed at the robot's true pose then."""
        for is_columns, run in itertools.groupby(views, key=lambda v: isinstance(v, ViewColumns)):
            items = list(run)
            parts = items if is_columns else [ViewColumns.of(items)]
            self._views.extend(parts)
            self._view_rows += sum(len(p) for p in parts)
        if self._view_rows >= FLUSH_EVERY * max(1, self.n) or world.done or not self._t:
            self._flush_views(world)  # with the world's columns (just sent when none are buffered)

    def log_event(self, t: float, text: str, level: str = "WARN") -> None:
        """A line in the recording's `events` log (robots leaving, joining, ...)."""
        self.rec.set_time("sim_time", duration=t)
        self.rec.log("events", rr.TextLog(text, level=level))

    def flush(self) -> None:
        if not self._t:
            return
        rec, n, k = self.rec, self.n, len(self._t)
        times = rr.TimeColumn("sim_time", duration=np.asarray(self._t))
        xy = np.concatenate(self._xy)
        send = rec.send_columns
        robots = rr.Points2D.columns(positions=xy, colors=np.concatenate(self._colors))
        send("world/robots", indexes=[times], columns=robots.partition([n] * k))
        arrows = rr.Arrows2D.columns(origins=xy, vectors=np.concatenate(self._arrows))
        send("world/headings", indexes=[times], columns=arrows.partition([n] * k))
        origins, vectors = (np.concatenate([part[i] for part in self._links]) for i in (0, 1))
        pairing = rr.Arrows2D.columns(origins=origins, vectors=vectors)
        send("world/pairing", indexes=[times], columns=pairing.partition([len(o) for o, _ in self._links]))
        origins, vectors = (np.concatenate([part[i] for part in self._stim]) for i in (0, 1))
        stim = rr.Arrows2D.columns(origins=origins, vectors=vectors)
        send("world/stimulus", indexes=[times], columns=stim.partition([len(o) for o, _ in self._stim]))
        if self._trail:
            trail_times = rr.TimeColumn("sim_time", duration=np.asarray(self._trail_t))
            trail = rr.Points2D.columns(positions=np.concatenate(self._trail))
            send("world/trails", indexes=[trail_times], columns=trail.partition([n] * len(self._trail)))
        for kind, rows in (("heading", self._heading), ("omega", self._omega)):
            scalars = rr.Scalars.columns(scalars=np.concatenate(rows))
            send(f"series/{kind}", indexes=[times], columns=scalars.partition([len(self.lines)] * k))
        for kind, top in STIMULUS_BANDS.items():  # a bar along the panel's top while the stimulus is on
            band = np.where(self._stim_on, top, np.nan)
            send(f"series/{kind}/stimulus", indexes=[times], columns=rr.Scalars.columns(scalars=band))
        for key, values in self._scalars.items():
            send(f"series/{key}", indexes=[times], columns=rr.Scalars.columns(scalars=np.asarray(values)))
        self._reset_buffers()

    def _flush_views(self, world: World) -> None:
        """Each robot's Views, in columns: where it perceives its neighbours, its leader, its terms, c and leader."""
        cols = ViewColumns.concat(self._views)
        self._views, self._view_rows = [], 0
        idx = np.flatnonzero((cols.robot >= 0) & (cols.robot < self.n) & (cols.tick <= world.tick))
        cols = cols.rows(idx[np.lexsort((cols.tick[idx], cols.robot[idx]))])  # robot by robot, tick by tick
        robots, starts = np.unique(cols.robot, return_index=True)
        ends = np.append(starts[1:], len(cols)) if len(cols) else starts
        rec, dt = self.rec, world.dt
        for rid, a, b in zip(robots.tolist(), starts.tolist(), ends.tolist(), strict=True):
            k, ticks = b - a, cols.tick[a:b]
            times = rr.TimeColumn("sim_time", duration=ticks * dt)
            pose = world.history_pose[ticks, rid]  # where it truly was when it perceived
            counts = np.diff(cols.offsets[a : b + 1])
            heard = cols.neighbours[cols.offsets[a] : cols.offsets[b], :3]
            owner = np.repeat(np.arange(k), counts)
            at = pose[owner]
            angle = at[:, 2] + heard[:, 2]
            pts = at[:, :2] + heard[:, 1:2] * np.column_stack([np.cos(angle), np.sin(angle)])
            lead = heard[:, 0] == cols.leader[a:b][owner]
            c, s = np.cos(pose[:, 2:3]), np.sin(pose[:, 2:3])
            body = cols.terms[a:b].reshape(k, 5, 2)
            terms = 0.05 * np.stack([c * body[..., 0] - s * body[..., 1], s * body[..., 0] + c * body[..., 1]], -1)
            base, send = f"view/world/{rid}", rec.send_columns
            send(f"{base}/heard", indexes=[times], columns=rr.Points2D.columns(positions=pts).partition(counts))
            leader_arrows = rr.Arrows2D.columns(origins=at[lead, :2], vectors=pts[lead] - at[lead, :2])
            send(
                f"{base}/leader",
                indexes=[times],
                columns=leader_arrows.partition(np.bincount(owner[lead], minlength=k)),
            )
            arrows = rr.Arrows2D.columns(origins=np.repeat(pose[:, :2], 5, axis=0), vectors=terms.reshape(-1, 2))
            send(f"{base}/terms", indexes=[times], columns=arrows.partition([5] * k))
            c_sent = np.log10(np.maximum(cols.c_sent[a:b], 1e-3))
            send(f"view/c/{rid}", indexes=[times], columns=rr.Scalars.columns(scalars=c_sent))
            leader = cols.leader[a:b].astype(float)
            send(f"view/leader/{rid}", indexes=[times], columns=rr.Scalars.columns(scalars=leader))
            if rid not in self._styled:
                self._styled.add(rid)
                color = PALETTE[rid % len(PALETTE)]
                rec.log(f"{base}/terms", rr.Arrows2D.from_fields(colors=TERM_COLORS), static=True)
                rec.log(f"{base}/heard", rr.Points2D.from_fields(radii=0.006, colors=[color]), static=True)
                rec.log(f"{base}/leader", rr.Arrows2D.from_fields(radii=0.003, colors=[color]), static=True)
                for series in ("c", "leader"):
                    rec.log(f"view/{series}/{rid}", rr.SeriesLines(colors=[color], names=[f"robot {rid}"]), static=True)

    def _log_axes(self, lo: np.ndarray, hi: np.ndarray) -> None:
        """The arena's frame around the swarm's extent, with ticks in metres and a scale bar below it (static: logged
        again at the end, around all the run's paths)."""
        x0, y0 = lo.min(axis=0) - AXES_MARGIN_M
        x1, y1 = hi.max(axis=0) + AXES_MARGIN_M
        step = nice_step(max(x1 - x0, y1 - y0))
        xs = np.arange(np.ceil(x0 / step), np.floor(x1 / step) + 1) * step
        ys = np.arange(np.ceil(y0 / step), np.floor(y1 / step) + 1) * step
        tick = 0.015 * max(x1 - x0, y1 - y0)
        frame = [[[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]]
        frame += [[[x, y0], [x, y0 + tick]] for x in xs] + [[[x0, y], [x0 + tick, y]] for y in ys]
        grey = [[150, 150, 150]]
        self.rec.log("world/axes/frame", rr.LineStrips2D(frame, colors=grey, radii=0.0015), static=True)
        bar_y = y0 - 6 * tick  # below the frame: the bar covers no robot
        bar = rr.LineStrips2D([[[x1 - step, bar_y], [x1, bar_y]]], colors=[[40, 40, 40]], radii=0.003)
        self.rec.log("world/axes/scale", bar, static=True)
        labels = [f"{x + 0.0:g}" for x in xs] + [f"{y + 0.0:g}" for y in ys] + [f"{step:g} m"]  # (+ 0.0: no "-0")
        at = [[x, y0 - 2 * tick] for x in xs] + [[x0 - 3 * tick, y] for y in ys] + [[x1 - step / 2, bar_y - 2 * tick]]
        marks = rr.Points2D(at, radii=0.0, labels=labels, show_labels=True, colors=[[90, 90, 90]])
        self.rec.log("world/axes/labels", marks, static=True)

    def _colour_by_final_groups(self, world: World) -> None:
        """The lines of Fig. 5-6 and the trails, coloured by each robot's final subgroup (static, so the colours
        hold at every time), as the figures are."""
        colors = group_colors(world.labels())
        names = [
            f"robot {i} (group {int(g) + 1})"
            for i, g in zip(self.lines.tolist(), group_index(world.labels())[self.lines].tolist(), strict=True)
        ]
        for kind in ("heading", "omega"):
            self.rec.log(f"series/{kind}", rr.SeriesLines(colors=colors[self.lines], names=names), static=True)
        self.rec.log("world/trails", rr.Points2D.from_fields(radii=TRAIL_RADIUS_M, colors=colors), static=True)
        xy = world.history_pose[: world.tick + 1, :, :2].reshape(-1, 2)
        self._log_axes(xy, xy)

    def close(self, world: World | None = None) -> None:
        self.flush()
        if world is not None:
            self._colour_by_final_groups(world)
        if world is not None and self._views:
            self._flush_views(world)
        self.rec.flush()
        self.rec.disconnect()

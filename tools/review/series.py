"""A run over time as a table: the flock's and each group's state at every tick, from its trajectory, in the
long (tidy) form a researcher plots or aggregates with pandas (`swarmsplit.load(run).timeseries`).

For review only: numpy's functions here, not the run's deterministic ones (nothing of a run depends on them).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import pandas as pd

SWARM = -1  # the `group` of a quantity of the whole swarm
COLUMNS = ("t", "tick", "quantity", "group", "value")


def timeseries(trajectory: dict[str, Any]) -> pd.DataFrame:
    """The long-form table of a trajectory (trajectory.npz's arrays: t, pose, omega, labels): a row per tick and
    quantity, and per group for the groups' quantities (`size`, `polarization`, `heading_deg`); the swarm's
    (`polarization`, `groups`, `mean_abs_omega`) with group -1. `mean_abs_omega` at tick k is that of the turn
    from tick k to k + 1 (none at the last tick)."""
    import pandas as pd

    t = np.asarray(trajectory["t"], dtype=float)
    pose = np.asarray(trajectory["pose"], dtype=float)
    labels = np.asarray(trajectory["labels"], dtype=np.int64)
    omega = np.asarray(trajectory["omega"], dtype=float)
    ticks, n = labels.shape
    c, s = np.cos(pose[:, :, 2]), np.sin(pose[:, :, 2])
    parts = []

    def swarm(quantity: str, values: np.ndarray) -> None:
        k = np.arange(len(values))
        parts.append(pd.DataFrame({"t": t[k], "tick": k, "quantity": quantity, "group": SWARM, "value": values}))

    swarm("polarization", np.hypot(c.mean(axis=1), s.mean(axis=1)))
    swarm("groups", np.array([len(np.unique(row)) for row in labels], dtype=float))
    swarm("mean_abs_omega", np.abs(omega).mean(axis=1) if omega.size else np.zeros(0))
    members = pd.DataFrame(
        {"tick": np.repeat(np.arange(ticks), n), "group": labels.ravel(), "c": c.ravel(), "s": s.ravel()}
    )
    g = members.groupby(["tick", "group"], sort=True).agg(size=("c", "size"), c=("c", "mean"), s=("s", "mean"))
    g = g.reset_index()
    g["t"] = t[g["tick"].to_numpy()]
    per_group = {
        "size": g["size"].astype(float),
        "polarization": np.hypot(g["c"], g["s"]),
        "heading_deg": np.degrees(np.arctan2(g["s"], g["c"])),
    }
    for quantity, values in per_group.items():
        parts.append(g[["t", "tick", "group"]].assign(quantity=quantity, value=np.asarray(values, dtype=float)))
    out = pd.concat(parts, ignore_index=True)[list(COLUMNS)]
    return out.sort_values(["tick", "group", "quantity"], kind="stable", ignore_index=True)

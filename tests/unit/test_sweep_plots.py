"""The plots a sweep draws of its aggregate."""

from __future__ import annotations


def test_a_grid_over_presets_and_two_fields_plots_each_preset(tmp_path):
    from swarmsplit.tools.studies.sweep import plot

    agg = [
        {
            "preset": p,
            "channel.loss": loss,
            "channel.latency_ms": lat,
            "split_rate": 0.5,
            "ci95_low": 0.3,
            "ci95_high": 0.7,
            "median_split_time_s": 50.0,
            "mean_final_polarization": 0.9,
            "mean_abs_omega_final": 0.07,
        }
        for p in ("calibrated", "robust")
        for loss in (0.0, 0.1)
        for lat in (0, 64)
    ]
    names = sorted(p.name for p in plot(agg, ["preset", "channel.loss", "channel.latency_ms"], tmp_path))
    assert names == sorted(
        f"{p}_{k}.png"
        for p in ("calibrated", "robust")
        for k in ("split_rate", "split_time", "final_polarization", "final_omega")
    )


def test_a_table_of_committed_sweeps_labels_each_by_what_sets_it_apart(tmp_path):
    """`swarmsplit table` on sweeps as committed (aggregate.csv, no cells/): each row labelled by its scenario,
    fixed fields, a controller other than the paper's, and its seeds where the sweeps' seeds differ."""
    import json

    from swarmsplit.tools.studies.sweep import _write_csv, combined_table

    agg = {
        "runs": 100,
        "splits": 7,
        "split_rate": 0.07,
        "ci95_low": 0.03,
        "ci95_high": 0.14,
        "median_split_time_s": 41.0,
        "mean_final_polarization": 0.84,
        "mean_abs_omega_final": 0.05,
        "mean_polarization_at_stimulus": "",
        "common_sizes": "9-1",
        "failures": "93 a lone robot",
        "commits": "abc1234",
    }
    dirs = []
    for name, controller, start, seeds in (
        ("a", "swarmsplit.agents.controller:PairingController", 500, 100),
        ("b", "flocking", 500, 100),
        ("c", "pairing", 0, 30),
    ):
        d = tmp_path / name
        d.mkdir()
        meta = {
            "grid": {},
            "seeds": seeds,
            "seed_start": start,
            "preset": "calibrated",
            "controller": controller,
            "scenario": "real_board",
            "fixed": {"stimulus.t_on": 30},
            "transport": "inproc",
        }
        (d / "sweep.json").write_text(json.dumps(meta))
        _write_csv(d / "aggregate.csv", [agg])
        dirs.append(d)
    rows = combined_table(dirs).splitlines()[2:]
    assert [r.split(" | ")[0] for r in rows] == [
        "| scenario real_board, stimulus.t_on=30, seeds 500-599",
        "| scenario real_board, stimulus.t_on=30, controller flocking, seeds 500-599",
        "| scenario real_board, stimulus.t_on=30, seeds 0-29",
    ]
    assert all("| 7/100 = 7% | [0.03, 0.14] | 41.0 |" in r and r.endswith("| 93 a lone robot |") for r in rows)

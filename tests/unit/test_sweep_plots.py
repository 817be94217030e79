"""The plots a sweep draws of its aggregate."""

from __future__ import annotations


def test_a_grid_over_presets_and_two_fields_plots_each_preset(tmp_path):
    from tools.studies.sweep import plot

    agg = [{"preset": p, "channel.loss": loss, "channel.latency_ms": lat, "split_rate": 0.5, "ci95_low": 0.3,
            "ci95_high": 0.7, "median_split_time_s": 50.0, "mean_final_polarization": 0.9,
            "mean_abs_omega_final": 0.07}
           for p in ("calibrated", "robust") for loss in (0.0, 0.1) for lat in (0, 64)]  # fmt: skip
    names = sorted(p.name for p in plot(agg, ["preset", "channel.loss", "channel.latency_ms"], tmp_path))
    assert names == sorted(f"{p}_{k}.png" for p in ("calibrated", "robust")
                           for k in ("split_rate", "split_time", "final_polarization", "final_omega"))  # fmt: skip

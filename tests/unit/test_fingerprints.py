"""Every preset's runs stay bit-identical: trajectories of a fixed set of runs against committed fingerprints.

A refactor must not move a single bit of any preset's run, so that every number in docs/ stays true. A
change that means to change the runs (a new reading of an equation, a new board model) regenerates the
fingerprints, and the numbers in docs/ that depend on them, with the command beside each:

    python -m tests.unit.test_fingerprints --write

A run is bit-identical only among machines of one numerics class (`tools.provenance.numerics`: the CPU's
SIMD level for numpy, the numpy and numba versions), so the file holds one set of fingerprints per class.
`--write` adds this machine's class; where the runs of a class the file had changed (a meant change) it drops
every other class's set, stale with it, so that the test skips there until someone writes it again.
"""

from __future__ import annotations

import hashlib
import json
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from tools.provenance import numerics

FILE = Path(__file__).with_name("fingerprints.json")
SHORT = {"run.duration_s": 25.0, "stimulus.t_on": 5.0, "stimulus.t_off": 15.0}  # the stimulus inside 25 s
CHANNELS = {
    "clean": {},
    "lossy": {"channel.loss": 0.1, "channel.latency_ms": 64.0, "channel.jitter_ms": 40.0},
    "bursty": {"channel.model": "gilbert_elliott", "channel.ge_p_gb": 0.1, "channel.ge_p_bg": 0.3,
               "channel.rx_cap": 5, "channel.range_spread": 0.2, "rab.power_noise_sigma": 0.6},
}  # fmt: skip
PRESETS = ("paper", "calibrated", "announced", "robust")
CASES = {f"{preset}-{ch}": (preset, None, CHANNELS[ch]) for preset in PRESETS for ch in CHANNELS}
CASES |= {f"{preset}-real_board": (preset, "real_board", {}) for preset in ("calibrated", "robust")}


def cpu_model() -> str:
    """The CPU's name, for the reader of the file (the class is what the test keys on)."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return "unknown"
    return next((ln.split(":", 1)[1].strip() for ln in lines if ln.startswith("model name")), "unknown")


def fingerprint(preset: str, scenario: str | None, overrides: dict, out: Path) -> str:
    """sha256 of every array of the run's trajectory.npz (seed 0, in process, as `swarmsplit run` makes it)."""
    from tools.launch import RunRequest, run
    from world.scenario import load_scenario

    req = RunRequest(scenario=load_scenario(scenario, {**SHORT, **overrides}), preset=preset, out=out, record=False,
                     transport="inproc", progress=False)  # fmt: skip
    assert run(req).exit_code == 0
    traj = np.load(out / "trajectory.npz")
    h = hashlib.sha256()
    for key in sorted(traj.files):
        h.update(key.encode())
        h.update(np.ascontiguousarray(traj[key]).tobytes())
    return h.hexdigest()


def committed_set() -> dict:
    """This machine's class of fingerprints, or a skip that names the classes the file has."""
    sets, mine = json.loads(FILE.read_text())["sets"], numerics()
    if mine not in sets:
        pytest.skip(f"no fingerprints for this machine's numerics ({mine}; the file has: "
                    f"{'; '.join(sorted(sets))}): python -m tests.unit.test_fingerprints --write on a clean main "
                    "adds them")  # fmt: skip
    return sets[mine]


@pytest.mark.parametrize("case", sorted(CASES))
def test_every_presets_runs_are_bit_identical_to_the_committed_fingerprints(case, tmp_path):
    committed = committed_set()
    preset, scenario, overrides = CASES[case]
    got = fingerprint(preset, scenario, overrides, tmp_path)
    assert got == committed["runs"][case], (
        f"{case}: the trajectory changed on {numerics()}. If the change is meant, regenerate the fingerprints "
        "and every number in docs/ that depends on them: python -m tests.unit.test_fingerprints --write"
    )


def test_the_file_names_the_classes_it_was_made_on():
    sets = json.loads(FILE.read_text())["sets"]
    assert sets and all(set(s["runs"]) == set(CASES) and s["cpu"] for s in sets.values())


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        raise SystemExit("usage: python -m tests.unit.test_fingerprints --write")
    with tempfile.TemporaryDirectory() as tmp:
        runs = {case: fingerprint(p, sc, o, Path(tmp) / case) for case, (p, sc, o) in sorted(CASES.items())}
    sets = json.loads(FILE.read_text()).get("sets", {}) if FILE.exists() else {}
    mine = sets.get(numerics())
    if mine is not None and mine["runs"] != runs:
        # the runs changed on a class the file had: a meant change, and every other class's set is stale with it
        stale = [k for k in sets if k != numerics()]
        print(f"the runs changed: dropped the sets of {'; '.join(stale) or 'no other class'}")
        sets = {}
    sets[numerics()] = {"cpu": cpu_model(), "runs": runs}
    FILE.write_text(json.dumps({"sets": dict(sorted(sets.items()))}, indent=2) + "\n")
    print(f"wrote {FILE}: {len(runs)} runs for {numerics()}")

"""Every preset's runs stay bit-identical: trajectories of a fixed set of runs against committed fingerprints.

A refactor must not move a single bit of any preset's run, so that every number in docs/ stays true. A
change that means to change the runs (a new reading of an equation, a new board model) regenerates the
fingerprints, and the numbers in docs/ that depend on them, with the command beside each:

    python -m tests.unit.test_fingerprints --write

A run is the same bits on every machine of one numerics class (`tools.provenance.numerics`: the CPU
architecture; nothing on a run's path depends on the SIMD level, the C library or the numpy and numba versions,
docs/architecture.md, "Determinism"), so the file holds one set per architecture. `--write` writes this
machine's; where the runs changed (a meant change) it drops every other class's set, stale with it. A class
without pins skips on a developer's machine and fails under CI (`CI` or SWARMSPLIT_REQUIRE_SYSTEM set), with
the command that writes them: the check across commits cannot switch itself off.

The same pins must hold with the CPU's features turned down (`test_..._at_x86_64_v2`): numpy's SIMD dispatch,
the C library's FMA builds and numba's target all held to x86-64-v2, the lowest level numpy runs on.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from swarmsplit.tools.experiment.provenance import numerics

FILE = Path(__file__).with_name("fingerprints.json")
SHORT = {"run.duration_s": 25.0, "stimulus.t_on": 5.0, "stimulus.t_off": 15.0}  # the stimulus inside 25 s
CHANNELS = {
    "clean": {},
    "lossy": {"channel.loss": 0.1, "channel.latency_ms": 64.0, "channel.jitter_ms": 40.0},
    "bursty": {
        "channel.model": "gilbert_elliott",
        "channel.ge_p_gb": 0.1,
        "channel.ge_p_bg": 0.3,
        "channel.rx_cap": 5,
        "channel.range_spread": 0.2,
        "rab.power_noise_sigma": 0.6,
    },
}
PRESETS = ("paper", "calibrated", "announced", "robust")
CASES = {f"{preset}-{ch}": (preset, None, CHANNELS[ch]) for preset in PRESETS for ch in CHANNELS}
CASES |= {f"{preset}-real_board": (preset, "real_board", {}) for preset in ("calibrated", "robust")}
ROOT = Path(__file__).resolve().parents[2]
# the preset robust_epuck was, folded into robust and kept as its search's best (its pins unchanged by the move)
EPUCK = ROOT / "studies/search/robust_epuck/best.toml"
CASES["robust_epuck-real_board"] = (str(EPUCK), "real_board", {})
# calibrated as it was before its announcement, whose runs docs/results.md's "Why the paper's method fails" reads
# (studies/ablate/calibrated_announce/without.toml: it pins every field calibrated took since, so its runs stay)
WITHOUT = ROOT / "studies/ablate/calibrated_announce/without.toml"
CASES["calibrated_without_announcement-clean"] = (str(WITHOUT), None, CHANNELS["clean"])


def cpu_model() -> str:
    """The CPU's name, for the reader of the file (the class is what the test keys on)."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return "unknown"
    return next((ln.split(":", 1)[1].strip() for ln in lines if ln.startswith("model name")), "unknown")


def fingerprint(preset: str, scenario: str | None, overrides: dict, out: Path) -> str:
    """sha256 of every array of the run's trajectory.npz (seed 0, in process, as `swarmsplit run` makes it)."""
    from swarmsplit.tools.experiment.launch import RunRequest, run
    from swarmsplit.world.scenario import load_scenario

    req = RunRequest(
        scenario=load_scenario(scenario, {**SHORT, **overrides}),
        preset=preset,
        out=out,
        record=False,
        transport="inproc",
        progress=False,
    )
    assert run(req).exit_code == 0
    traj = np.load(out / "trajectory.npz")
    h = hashlib.sha256()
    for key in sorted(traj.files):
        h.update(key.encode())
        h.update(np.ascontiguousarray(traj[key]).tobytes())
    return h.hexdigest()


WRITE = "python -m tests.unit.test_fingerprints --write"


def under_ci() -> bool:
    return (
        os.environ.get("CI", "").lower() not in ("", "0", "false") or os.environ.get("SWARMSPLIT_REQUIRE_SYSTEM") == "1"
    )


def committed_set() -> dict:
    """This machine's class of fingerprints; without one, a skip that names the classes the file has, or under CI
    a failure with the command that writes them."""
    sets, mine = json.loads(FILE.read_text())["sets"], numerics()
    if mine not in sets:
        why = (
            f"no fingerprints for this machine's numerics class {mine!r} (the file has: {'; '.join(sorted(sets))}): "
            f"`{WRITE}` on a clean main writes them"
        )
        if under_ci():
            pytest.fail(why)
        pytest.skip(why)
    return sets[mine]


# numpy's dispatch, the C library's ifunc choice and numba's code generation, each held to x86-64-v2
LOWER_LEVELS = {
    "x86_64_v2": {
        "NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR",
        "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX,-AVX512F",
        "NUMBA_CPU_NAME": "x86-64-v2",
    },
}
LEVEL_CASES = ("announced-lossy", "calibrated-bursty", "paper-clean", "robust-real_board")


@pytest.mark.parametrize("case", sorted(CASES))
def test_every_presets_runs_are_bit_identical_to_the_committed_fingerprints(case, tmp_path):
    committed = committed_set()
    preset, scenario, overrides = CASES[case]
    got = fingerprint(preset, scenario, overrides, tmp_path)
    assert got == committed["runs"][case], (
        f"{case}: the trajectory changed on {numerics()}. If the change is meant, regenerate the fingerprints "
        "and every number in docs/ that depends on them: python -m tests.unit.test_fingerprints --write"
    )


@pytest.mark.parametrize("level", sorted(LOWER_LEVELS))
def test_the_fingerprints_hold_with_the_cpus_features_turned_down_to_x86_64_v2(level, tmp_path):
    if platform.machine() != "x86_64":
        pytest.skip("the levels are x86-64's")
    committed = committed_set()
    env = os.environ | LOWER_LEVELS[level] | {"NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    r = subprocess.run(
        [sys.executable, "-m", "tests.unit.test_fingerprints", "--print", *LEVEL_CASES],
        env=env,
        capture_output=True,
        text=True,
        timeout=240,
        cwd=ROOT,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    got = json.loads(r.stdout.splitlines()[-1])
    assert got["simd"] == "X86_V2" and got["numba"] == "x86-64-v2"  # the features were turned down
    assert got["runs"] == {case: committed["runs"][case] for case in LEVEL_CASES}


def test_the_file_names_the_classes_it_was_made_on():
    sets = json.loads(FILE.read_text())["sets"]
    assert sets and all(set(s["runs"]) == set(CASES) and s["cpu"] for s in sets.values())


def _print(cases: list[str]) -> None:
    """The fingerprints of `cases` as one JSON line, with the SIMD level and numba target they were made at."""
    from swarmsplit.tools.experiment.provenance import cpu

    with tempfile.TemporaryDirectory() as tmp:
        runs = {case: fingerprint(*CASES[case], Path(tmp) / case) for case in cases}
    print(json.dumps({"simd": cpu()["numpy_simd"], "numba": cpu()["numba_target"], "runs": runs}))


if __name__ == "__main__":
    if sys.argv[1:2] == ["--print"] and set(sys.argv[2:]) <= set(CASES):
        _print(sys.argv[2:] or sorted(CASES))
        raise SystemExit(0)
    if sys.argv[1:] != ["--write"]:
        raise SystemExit(f"usage: {WRITE}  |  python -m tests.unit.test_fingerprints --print [CASE...]")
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

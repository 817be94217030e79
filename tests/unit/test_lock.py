"""The lock of exact versions (requirements/lock.txt) that CI and the README's test command install: it holds
every dependency pyproject.toml names, each at a version its range allows, and provenance reads it."""

from __future__ import annotations

import tomllib
from pathlib import Path

from packaging.requirements import Requirement

from swarmsplit.tools.experiment.provenance import environment, read_lock

ROOT = Path(__file__).resolve().parents[2]
LOCK = ROOT / "requirements" / "lock.txt"


def declared() -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    return [Requirement(r) for r in [*project["dependencies"], *project["optional-dependencies"]["test"]]]


def test_the_lock_pins_every_declared_dependency_within_its_range():
    locked = read_lock(LOCK)
    bad = []
    for req in declared():
        name = req.name.lower().replace("_", "-")
        if name not in locked:
            bad.append(f"{name}: not in the lock")
        elif not req.specifier.contains(locked[name], prereleases=True):
            bad.append(f"{name}: locked at {locked[name]}, outside {req.specifier}")
    assert bad == [], "refresh the lock with the command in requirements/lock.in"


def test_the_lock_holds_the_build_backend_for_a_build_without_isolation():
    assert {"setuptools", "wheel"} <= set(read_lock(LOCK))


def test_every_line_of_the_lock_that_pins_a_version_carries_its_hashes():
    lines = LOCK.read_text().splitlines()
    pins = [n for n, line in enumerate(lines) if "==" in line and not line.lstrip().startswith("#")]
    assert pins and all(lines[n + 1].strip().startswith("--hash=sha256:") for n in pins)


def test_provenance_says_whether_what_is_installed_is_the_lock(tmp_path):
    env = environment()
    assert env["lock"] == "requirements/lock.txt" and env["packages"]["numpy"]
    assert env["matches_lock"] == (env["differs_from_lock"] == [])
    fake = tmp_path / "lock.txt"
    fake.write_text("numpy==0.0.1 \\\n    --hash=sha256:00\nzipp==9 ; python_version < '3.0'\n")
    assert read_lock(fake) == {"numpy": "0.0.1"}  # a marker for another interpreter does not apply

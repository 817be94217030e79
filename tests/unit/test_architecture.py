"""The layering of the house, checked: a forbidden import anywhere (at the top of a module or inside a function)
fails here, naming the file and the import.

    bus_schema   the contract: imports nothing of the project (numpy and numba only in rx_batch, the world's)
    support      typed TOML, zenoh session, security: only bus_schema
    agents       the controller and the robot process: never the world, tools, rerun or numpy; only the robot
                 process (agents/process.py) touches zenoh
    world        never agents or tools
    tools, dev   on top: anything
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PROJECT = ("agents", "world", "bus_schema", "support", "tools", "dev")

FORBIDDEN = {
    "bus_schema": {"agents", "world", "support", "tools", "dev", "zenoh", "rerun"},
    "support": {"agents", "world", "tools", "dev", "rerun", "numpy"},
    "agents": {"world", "tools", "dev", "rerun", "numpy", "numba", "matplotlib"},
    "world": {"agents", "tools", "dev"},
}
ZENOH_ALLOWED = {"agents/process.py"}  # the controller's modules never import zenoh; the robot process does
NUMPY_ALLOWED_IN_BUS_SCHEMA = {"bus_schema/rx_batch.py"}  # the world's array form (numpy, numba); robots never load it


def imports_of(path: Path) -> set[str]:
    """Top-level names of every module `path` imports, anywhere in it."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


def sources(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_no_module_imports_across_its_layer(package):
    bad = []
    for path in sources(package):
        rel = path.relative_to(ROOT).as_posix()
        names = imports_of(path)
        forbidden = set(FORBIDDEN[package])
        if package == "agents" and rel not in ZENOH_ALLOWED:
            forbidden.add("zenoh")
        if package == "bus_schema" and rel not in NUMPY_ALLOWED_IN_BUS_SCHEMA:
            forbidden |= {"numpy", "numba"}
        bad += [f"{rel} imports {name}" for name in sorted(names & forbidden)]
    assert bad == []


def test_the_checker_sees_an_import_hidden_in_a_function(tmp_path):
    sneaky = tmp_path / "m.py"
    sneaky.write_text("def f():\n    from world.sim import World\n    import rerun as rr\n")
    assert imports_of(sneaky) == {"world", "rerun"}


@pytest.mark.parametrize("module", ["agents.process", "tools.echo_robot", "tools.cli"])  # cli: `swarmsplit agent --id`
def test_a_robot_process_loads_neither_numpy_nor_rerun_nor_numba(module):
    # what a robot process has loaded once its controller is built and zenoh imported, as in its main()
    code = (
        f"import sys, zenoh, {module}\n"
        "from agents.interface import controller_factory\n"
        "controller_factory('pairing', 'announced')(0)\n"
        "heavy = ('numpy', 'rerun', 'numba', 'matplotlib', 'world', 'tools.bench')\n"
        "print(sorted(m for m in heavy if m in sys.modules))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"

"""The layering of the house, checked: a forbidden import anywhere (at the top of a module or inside a function)
fails here, naming the file and the import. Every folder is installed under `swarmsplit` (`swarmsplit.agents` is
agents/), so an import is read by the folder it reaches; `swarmsplit` alone is the public face, above them all.

    bus_schema   the contract: imports nothing of the project (numpy and numba only in rx_batch, the world's)
    runtime      typed TOML, zenoh session, security, deterministic maths: only bus_schema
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
PROJECT = ("agents", "world", "bus_schema", "runtime", "tools")  # the folders installed under swarmsplit
FACE = "swarmsplit"  # the public face (swarmsplit/__init__.py): above every folder, imported by none of them

FORBIDDEN = {
    "bus_schema": {"agents", "world", "runtime", "tools", "dev", "zenoh", "rerun", FACE},
    "runtime": {"agents", "world", "tools", "dev", "rerun", "numpy", FACE},
    "agents": {"world", "tools", "dev", "rerun", "numpy", "numba", "matplotlib", FACE},
    "world": {"agents", "tools", "dev", FACE},
    "tools": {"dev", FACE},
}
ZENOH_ALLOWED = {"agents/process.py"}  # the controller's modules never import zenoh; the robot process does
NUMPY_ALLOWED_IN_BUS_SCHEMA = {"bus_schema/rx_batch.py"}  # the world's array form (numpy, numba); robots never load it
# the compiled forms, which robot processes never load (test_a_robot_process_loads_neither_...): the controller's
# batched step for in-process studies, and detmath's functions for compiled kernels
COMPILED_ALLOWED = {"agents/batched.py": {"numpy", "numba"}, "runtime/detmath_numba.py": {"numba", "llvmlite"}}


def place_of(module: str) -> str:
    """Where an import reaches: a folder of the project (`swarmsplit.world.sim` -> world), the public face
    (`swarmsplit`), or another package by its top-level name (`numpy.linalg` -> numpy)."""
    parts = module.split(".")
    return parts[1] if parts[0] == FACE and len(parts) > 1 else parts[0]


def imported_modules(path: Path) -> list[str]:
    """Every module `path` imports, anywhere in it, as written."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append(node.module)
    return out


def imports_of(path: Path) -> set[str]:
    """The places (`place_of`) of every module `path` imports, anywhere in it."""
    return {place_of(m) for m in imported_modules(path)}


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
        if package == "runtime":
            forbidden |= {"numba", "llvmlite"}
        forbidden -= COMPILED_ALLOWED.get(rel, set())
        bad += [f"{rel} imports {name}" for name in sorted(names & forbidden)]
    assert bad == []


# tools/ as rooms (docs/architecture.md): which room may not import which, by module path
ROOMS = ("options", "experiment", "studies", "bench", "netlab", "review", "api", "cli")
ROOM_FORBIDDEN = {
    "options": {"experiment", "studies", "bench", "netlab", "review", "api", "cli"},  # light: every parser's
    "experiment": {"studies", "bench", "netlab", "review", "api", "cli"},
    "studies": {"bench", "netlab", "review", "api", "cli"},
    "bench": {"api", "cli"},
    "netlab": {"experiment", "studies", "bench", "review", "api", "cli"},
    "review": {"studies", "bench", "netlab", "api", "cli"},
    "api": {"cli"},
    "cli": {"experiment", "studies", "bench", "netlab", "review"},  # through the API (and options)
}
# what the command line takes from a room directly, and why
CLI_DIRECT = {
    "tools/cli/bench.py": {"bench"},  # the reports' text and their file (tools/bench/*: format_*, save)
    "tools/cli/network.py": {"netlab"},  # `swarmsplit netproxy` is the proxy's own parser and loop
    "tools/cli/studies.py": {"studies"},  # the --set grid's syntax, to count the runs it names
}


def room_of(path: Path) -> str | None:
    rel = path.relative_to(ROOT / "tools").parts
    room = rel[0].removesuffix(".py")
    return room if room in ROOMS else None


def rooms_imported(path: Path) -> set[str]:
    """The rooms of tools/ that `path` imports, anywhere in it."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + (
                [f"{node.module}.{a.name}" for a in node.names] if node.module == f"{FACE}.tools" else []
            )
        for name in names:
            parts = name.split(".")
            if parts[:2] == [FACE, "tools"] and len(parts) > 2 and parts[2] in ROOMS:
                out.add(parts[2])
    return out


def test_every_module_of_tools_is_in_a_room_and_no_room_imports_across_its_walls():
    bad, homeless = [], []
    for path in sources("tools"):
        rel = path.relative_to(ROOT).as_posix()
        room = room_of(path)
        if room is None:
            if path.name != "__init__.py" or path.parent != ROOT / "tools":
                homeless.append(rel)
            continue
        forbidden = ROOM_FORBIDDEN[room] - CLI_DIRECT.get(rel, set())
        bad += [f"{rel} imports tools.{r}" for r in sorted(rooms_imported(path) & forbidden)]
    assert homeless == [] and bad == []


def test_the_checker_sees_an_import_hidden_in_a_function(tmp_path):
    sneaky = tmp_path / "m.py"
    sneaky.write_text("def f():\n    from swarmsplit.world.sim import World\n    import rerun as rr\n")
    assert imports_of(sneaky) == {"world", "rerun"}


def test_every_import_of_the_project_goes_through_its_one_installed_name():
    # `import world` finds the folder only from the checkout (and a second copy of every module with it)
    bad = [
        f"{path.relative_to(ROOT)} imports {m}"
        for folder in (*PROJECT, "swarmsplit", "dev", "tests")
        for path in sources(folder)
        for m in imported_modules(path)
        if m.split(".")[0] in (*PROJECT, "support")
    ]
    assert bad == []


@pytest.mark.parametrize(
    "module, setup",
    [
        ("swarmsplit.agents.process", ""),
        ("swarmsplit.tools.bench.echo_robot", ""),
        ("swarmsplit.tools.cli", "swarmsplit.tools.cli.build_parser()"),
    ],
)  # cli: `swarmsplit agent --id` parses with every command's parser
def test_a_robot_process_loads_neither_numpy_nor_rerun_nor_numba(module, setup):
    # what a robot process has loaded once its controller is built and zenoh imported, as in its main()
    code = (
        f"import sys, zenoh, {module}\n{setup}\n"
        "from swarmsplit.agents.interface import controller_factory\n"
        "controller_factory('pairing', 'announced')(0)\n"
        "heavy = ('numpy', 'rerun', 'numba', 'matplotlib', 'pandas', 'swarmsplit.world', 'swarmsplit.tools.api',\n"
        "         'swarmsplit.tools.bench.system')\n"
        "print(sorted(m for m in heavy if m in sys.modules))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


# ------------------------------------------------------------------ numerics that do not depend on the CPU

# A run's path: everything that moves a bit of a trajectory or a summary (the recording only draws, and is not).
RUN_PATH = ("agents", "world", "bus_schema")
NOT_RUN_PATH = {"world/recording.py"}
# functions whose last bit the C library or numpy picks by the CPU (docs/architecture.md, "Determinism"); the run's
# path calls runtime/detmath.py's instead
TRANSCENDENTAL = {
    "sin",
    "cos",
    "tan",
    "asin",
    "acos",
    "atan",
    "atan2",
    "sinh",
    "cosh",
    "tanh",
    "asinh",
    "acosh",
    "atanh",
    "exp",
    "expm1",
    "exp2",
    "log",
    "log1p",
    "log2",
    "log10",
    "pow",
    "cbrt",
    "erf",
    "erfc",
    "gamma",
    "lgamma",
}
NUMPY_ONLY = {
    "arcsin",
    "arccos",
    "arctan",
    "arctan2",
    "power",
    "float_power",
    "hypot",
    "angle",
    "interp",
    "dot",
    "matmul",
    "inner",
    "vdot",
    "einsum",
    "tensordot",
    "mean",
    "average",
    "std",
    "var",
    "linalg",
    "sinc",
    "logaddexp",
    "deg2rad",
    "rad2deg",
}
GENERATOR_DRAWS = {
    "standard_normal",
    "normal",
    "exponential",
    "choice",
    "integers",
    "default_rng",
    "lognormal",
    "permutation",
    "shuffle",
    "gamma",
    "beta",
    "poisson",
    "binomial",
}


def cpu_dependent_numerics(path: Path) -> list[str]:
    """Every place in `path` that computes a float in a way whose last bit may depend on the CPU, numpy's SIMD
    level or the version of numpy or Python: the C library's elementary functions through math or numpy, `**`
    and pow, matrix products, numpy's float reductions and Generator distributions, and the builtin sum of
    floats (compensated from Python 3.12 on)."""
    out = []
    name = path.relative_to(ROOT).as_posix() if path.is_relative_to(ROOT) else path.name
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        where = f"{name}:{getattr(node, 'lineno', 0)}"
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow | ast.MatMult):
            out.append(f"{where} {'**' if isinstance(node.op, ast.Pow) else '@'}")
        elif isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
            base, name = node.value.id, node.attr
            if base == "math" and name in TRANSCENDENTAL:
                out.append(f"{where} math.{name}")
            elif base in ("np", "numpy") and name in TRANSCENDENTAL | NUMPY_ONLY:
                out.append(f"{where} np.{name}")
        elif isinstance(node, ast.Attribute) and node.attr in GENERATOR_DRAWS | {"mean"}:
            out.append(f"{where} .{node.attr}")
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in ("pow", "sum"):
            out.append(f"{where} {node.func.id}()")
        elif isinstance(node, ast.ImportFrom) and node.module in ("math", "numpy") and node.level == 0:
            out += [f"{where} from {node.module} import {a.name}" for a in node.names if a.name in TRANSCENDENTAL]
    return out


def test_nothing_on_a_runs_path_computes_a_float_the_cpu_can_change():
    bad = []
    for package in RUN_PATH:
        for path in sources(package):
            if path.relative_to(ROOT).as_posix() not in NOT_RUN_PATH:
                bad += cpu_dependent_numerics(path)
    assert bad == [], "use runtime/detmath.py, products and ordered loops (docs/architecture.md, 'Determinism')"


def test_the_numerics_checker_sees_each_kind_of_cpu_dependent_float(tmp_path):
    sneaky = tmp_path / "m.py"
    sneaky.write_text(
        "import math\nimport numpy as np\nfrom math import exp\n"
        "a = math.sin(1.0) + np.arctan2(1, 2) + 2.0 ** 0.5 + pow(2, 3) + sum([0.1, 0.2])\n"
        "b = np.ones(2) @ np.ones(2) + np.ones(3).mean()\n"
        "c = np.random.default_rng(0).standard_normal(3)\n"
    )
    found = {item.split(" ", 1)[1] for item in cpu_dependent_numerics(sneaky)}
    assert found == {
        "math.sin",
        "np.arctan2",
        "**",
        "pow()",
        "sum()",
        "@",
        ".mean",
        ".default_rng",
        ".standard_normal",
        "from math import exp",
    }


def test_the_options_every_parser_builds_from_load_no_world():
    # every command's parser is built before the command is known: `swarmsplit agent` must stay small
    assert imports_of(ROOT / "tools" / "options.py") & {"world", "numpy", "numba", "rerun", "pandas"} == set()

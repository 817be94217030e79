"""The docs tell the truth about the code: every section a page or a comment points at exists, every file a page
names exists, every `swarmsplit` command written in a page is accepted by the command line at this code
(`--check`: every option and file validated, nothing started), a share of them runs for real with one seed,
and every name docs/api.md gives is in the installed `swarmsplit` module."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

import swarmsplit
from swarmsplit.tools.cli import main

ROOT = Path(__file__).resolve().parents[2]
PAGES = [*sorted((ROOT / "docs").glob("*.md")), ROOT / "README.md"]
SOURCES = [
    p
    for p in ROOT.rglob("*")
    if p.suffix in (".py", ".toml", ".md")
    and p.is_file()
    and not {".venv", "build", ".git", "studies"} & set(p.relative_to(ROOT).parts)
    and p.name != "test_docs.py"
]

# (docs/robustness.md, "The real E-puck") or docs/method.md ("Options removed") or docs/api.md, 'Run'
SECTION_REF = re.compile(r"docs/([\w-]+\.md)(?![\"'])\)?[,:]?\s*\(?[\"']([^\"'\n]{3,80})[\"']")
# `world/rab.py`, `agents/presets/paper.toml`, `world/kinematics.py: integrate_unicycle`
PATH_REF = re.compile(
    r"`((?:agents|world|tools|runtime|bus_schema|dev|docs|tests|requirements|swarmsplit|\.ci)"
    r"/[\w./-]*\w)(?::[^`]*)?`"
)


def headings(page: Path) -> set[str]:
    return {ln.lstrip("#").strip().replace("`", "") for ln in page.read_text().splitlines() if ln.startswith("#")}


def test_every_section_a_page_or_a_comment_points_at_exists():
    missing = []
    for src in SOURCES:
        for m in SECTION_REF.finditer(src.read_text(errors="replace")):
            page = ROOT / "docs" / m.group(1)
            title = m.group(2).replace("`", "").strip()
            if not page.exists():
                missing.append(f"{src.relative_to(ROOT)}: docs/{m.group(1)} does not exist")
            elif not any(h == title or h.startswith(title) for h in headings(page)):
                missing.append(f"{src.relative_to(ROOT)}: docs/{m.group(1)} has no section {title!r}")
    assert not missing, "\n".join(missing)


def test_every_file_a_page_names_exists():
    missing = []
    for page in PAGES:
        for m in PATH_REF.finditer(page.read_text()):
            path = m.group(1)
            if any(c in path for c in "*<>{}") or "." not in path.rsplit("/", 1)[-1]:
                continue  # a pattern, or a rerun entity path (world/robots) rather than a file
            if not (ROOT / path).exists():
                missing.append(f"{page.relative_to(ROOT)}: {path}")
    assert not missing, "\n".join(missing)


def commands() -> list[tuple[str, list[str]]]:
    """Every `swarmsplit ...` command in a shell block of a page: (where, argv after `swarmsplit`)."""
    out = []
    for page in PAGES:
        for block in re.findall(r"```(?:sh|bash)\n(.*?)```", page.read_text(), flags=re.S):
            for line in block.replace("\\\n", " ").splitlines():
                line = line.split("  #")[0].strip()
                m = re.match(r"^(?:\.venv/bin/)?swarmsplit (.+)$", line)
                if not m or "$" in line or "..." in line or "[" in line.split("--set")[0]:
                    continue
                out.append((f"{page.name}: {line}", shlex.split(m.group(1))))
    return out


CLI = [sys.executable, "-m", "swarmsplit.tools.cli"]  # `swarmsplit`, whether or not the venv's bin is on PATH
# commands that read what the command before them in the page wrote (a run, a sweep), or start a server
READS_EARLIER = ("view", "table", "agent", "world")


@pytest.mark.parametrize(("where", "argv"), commands(), ids=[w for w, _ in commands()])
def test_every_command_in_the_docs_is_accepted_at_this_code(where, argv, capsys, monkeypatch, tmp_path):
    # explain RUN of a run made before it; a committed study, or one of its runs, is checked as any command
    given = ROOT / argv[1] if argv[0] == "explain" and len(argv) > 1 and not argv[1].startswith("-") else None
    reads_a_run = given is not None and not given.exists() and not (given.parent.parent / "sweep.json").exists()
    if argv[0] in READS_EARLIER or "--viewer-load" in argv or reads_a_run:
        pytest.skip("reads the output of the command before it in the page")
    monkeypatch.chdir(ROOT)
    code = main(["--check", *argv])
    assert code == 0, f"{where}\n{capsys.readouterr().err}"


def test_every_table_of_committed_sweeps_in_the_docs_is_what_the_command_beside_it_prints():
    """A `swarmsplit table` of sweeps whose tables are committed (their runs are not) prints, on a fresh clone,
    the table the page shows beside it."""
    from swarmsplit.tools.studies.sweep import combined_table

    tables = [
        (w, a[1:])
        for w, a in commands()
        if a[0] == "table" and all((ROOT / d / "aggregate.csv").exists() for d in a[1:])
    ]
    assert tables, "no `swarmsplit table` of committed sweeps in the docs"
    for where, dirs in tables:
        page = next(p for p in PAGES if p.name == where.split(":")[0]).read_text()
        assert combined_table([ROOT / d for d in dirs]) in page, where


def test_the_results_command_of_the_docs_runs_for_real():
    """`swarmsplit results` (docs/results.md) reads the committed studies and prints the table the page shows."""
    r = subprocess.run([*CLI, "results"], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[0] in (ROOT / "docs/results.md").read_text()


def test_a_sweep_of_the_docs_runs_for_real_with_one_seed(tmp_path):
    """The first sweep of docs/results.md's ablations, cut to one seed and a short run."""
    r = subprocess.run(
        [
            *CLI,
            "sweep",
            "--out",
            str(tmp_path / "s"),
            "--set",
            "preset=calibrated,robust",
            "--scenario",
            "real_board",
            "--seeds",
            "1",
            "--fix",
            "run.duration_s=45",
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert "| calibrated |" in r.stdout and "| robust |" in r.stdout


def test_every_name_the_api_page_gives_is_in_the_swarmsplit_module_and_every_public_name_is_on_it():
    text = (ROOT / "docs/api.md").read_text()
    called = set(re.findall(r"swarmsplit\.([A-Za-z_]\w*)", text)) | set(re.findall(r"^\| `([a-z_]\w*)\(", text, re.M))
    assert called, "docs/api.md names no function"
    assert sorted(n for n in called if not hasattr(swarmsplit, n)) == []  # no function the module does not have
    mentioned = set(re.findall(r"`(?:swarmsplit\.)?([A-Za-z_]\w*)", text))
    assert sorted(set(swarmsplit.__all__) - mentioned) == []  # and every public name documented

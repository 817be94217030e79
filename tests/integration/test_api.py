"""The Python API (docs/api.md): what the command line does, by keyword, returning typed records and tables;
and the example study in docs/examples/, run as a user would run it."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import swarmsplit
from swarmsplit.runtime.typed_toml import ConfigError

ROOT = Path(__file__).resolve().parents[2]


def test_a_run_returns_its_typed_summary_and_trajectory_and_reads_back_the_same(tmp_path):
    r = swarmsplit.run(transport="inproc", robots=4, duration=2.0, seed=3, out=tmp_path / "run", record=False)
    assert isinstance(r.summary, swarmsplit.RunSummary) and r.exit_code == 0 and r.summary.completed
    assert r.summary.seed == 3 and r.summary.robots == 4 and r.summary.ticks == round(2.0 / 0.064)
    assert r.trajectory["pose"].shape == (r.summary.ticks + 1, 4, 3)
    again = swarmsplit.load(tmp_path / "run")
    assert isinstance(again, swarmsplit.Run) and again.summary == r.summary


def test_bad_input_is_a_config_error_naming_it_and_an_unknown_keyword_a_type_error(tmp_path):
    with pytest.raises(ConfigError, match=r"robots: expected an integer >= 1, got 0"):
        swarmsplit.check_run(robots=0, transport="inproc")
    with pytest.raises(ConfigError, match="no such directory"):
        swarmsplit.load(tmp_path / "nowhere")
    with pytest.raises(TypeError):
        swarmsplit.run(robot=3)  # type: ignore[call-arg]


def test_the_example_study_runs_and_draws_its_figure(tmp_path):
    out = tmp_path / "study"
    r = subprocess.run(
        [
            sys.executable,
            str(ROOT / "docs/examples/loss_study.py"),
            "--out",
            str(out),
            "--seeds",
            "2",
            "--duration",
            "3",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    assert (out / "split_rate_by_loss.png").stat().st_size > 0
    for controller in ("pairing", "flocking"):
        s = swarmsplit.load(out / controller)
        assert isinstance(s, swarmsplit.Sweep) and len(s.runs) == 6 and sorted(s.rates["channel.loss"]) == [0, 0.2, 0.4]


def python_examples() -> list[tuple[str, str]]:
    """Every ```python block of the docs, by page and line."""
    import re

    out = []
    for page in sorted((ROOT / "docs").glob("*.md")):
        text = page.read_text()
        for m in re.finditer(r"```python\n(.*?)```", text, re.S):
            out.append((f"{page.name}:{text[: m.start()].count(chr(10)) + 1}", m.group(1)))
    return out


@pytest.mark.parametrize(("where", "code"), python_examples(), ids=[w for w, _ in python_examples()])
def test_every_python_example_of_the_docs_runs_as_written_as_a_script(where, code, tmp_path):
    script = tmp_path / "example.py"
    script.write_text(code)
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=240, cwd=tmp_path)
    assert r.returncode == 0, f"{where}\n{r.stderr[-3000:]}"
    assert "Traceback" not in r.stderr


def test_an_experiment_file_sets_a_sweep_and_is_kept_beside_it_and_the_flags_lay_over_it(tmp_path):
    exp = tmp_path / "exp.toml"
    exp.write_text(
        'preset = "robust"\nseeds = 2\n[set]\n"run.duration_s" = 3.0\n[grid]\n"channel.loss" = [0.0, 0.2]\n'
        '[conditions.one]\n"run.robots" = 4\n[conditions.two]\n"run.robots" = 6\n'
    )
    s = swarmsplit.sweep(experiment=exp, out=tmp_path / "sw", fix={"run.duration_s": 2.0})
    assert (tmp_path / "sw" / "experiment.toml").read_text() == exp.read_text()
    assert len(s.runs) == 2 * 2 * 2 and set(s.runs["condition"]) == {"one", "two"}
    assert set(s.runs["duration_s"].round(1)) == {2.0}  # the keyword's fix lies over the file's
    assert set(s.runs.groupby("condition")["group_sizes"].first().map(sum)) == {4, 6}
    with pytest.raises(ConfigError, match=r"exp\.toml: seeds: not a key of a run's experiment"):
        swarmsplit.run(experiment=exp, transport="inproc")


@pytest.mark.parametrize(("where", "code"), python_examples(), ids=[w for w, _ in python_examples()])
def test_every_python_example_of_the_docs_runs_as_written_in_a_notebooks_cell(where, code, tmp_path):
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(code)])
    client = NotebookClient(nb, timeout=240, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}})
    client.execute()  # raises CellExecutionError, with the cell's traceback, when the example fails
    errors = [o for o in nb.cells[0].outputs if o.get("output_type") == "error"]
    assert errors == [], f"{where}: {errors}"

"""The developer tools (dev/, not installed with the package) run and report what they measure."""

from __future__ import annotations

from pathlib import Path

import pytest


def test_the_profiling_tools_run_and_report_what_they_measure():
    from dev.profile_world import agent_breakdown, profile_agent, profile_world, world_breakdown

    out = world_breakdown(80, 2)
    assert out.startswith("80 robots") and "board model" in out and "RxBatch.encode" in out
    assert "us per agent and tick" in profile_agent(10, 3)
    assert "function calls" in profile_world(80, 2)
    rows = [line.rsplit(None, 2)[:2] for line in agent_breakdown(10, 3, repeats=2).splitlines()[1:]]
    parts = {name.strip(): float(us) for name, us in rows}
    assert set(parts) == {
        "decode_rx",
        "of which msgpack.unpackb",
        "of which bearing blocks",
        "Controller.step",
        "encode (Tx)",
    }
    assert all(us > 0 for us in parts.values()) and parts["of which msgpack.unpackb"] < parts["decode_rx"]


def test_perf_samples_are_split_by_process_and_library():
    from dev.profile_world import split_samples

    lines = [
        "  100  7f00 (/usr/lib/libpython3.11.so.1.0)",  # the world's interpreter
        "  100  7f01 (/venv/numpy/_core/_multiarray_umath.cpython-311-x86_64-linux-gnu.so)",
        "  201  ffff ([kernel.kallsyms])",  # an agent in the kernel
        "  202  7f02 (/venv/zenoh/zenoh.abi3.so)",
        "  202  7f03 (/venv/msgpack/_cmsgpack.cpython-311-x86_64-linux-gnu.so)",
        "    0  ffff ([kernel.kallsyms])",  # idle
        "  999  7f04 (/usr/lib/x86_64-linux-gnu/libc.so.6)",  # another process
        "garbage",
    ]
    assert split_samples(lines, world_pid=100, agent_pids={201, 202}) == {
        ("world", "Python interpreter and C modules"): 1,
        ("world", "numpy"): 1,
        ("agents", "kernel"): 1,
        ("agents", "zenoh"): 1,
        ("agents", "Python interpreter and C modules"): 1,
        ("idle", ""): 1,
        ("other", "libc, libm"): 1,
    }


@pytest.mark.parametrize("batched", [True, False])
def test_the_study_breakdown_splits_a_runs_tick_into_parts_that_add_up(batched):
    from dev.profile_world import study_breakdown

    text = study_breakdown(3, repeats=1, batched=batched)
    rows = {
        line.split(" | ")[0].strip("| "): float(line.split(" | ")[1])
        for line in text.splitlines()
        if line.startswith("| ") and "ms a tick" not in line
    }
    assert set(rows) == {
        "controller steps",
        "world: sensing",
        "world: step",
        "exchange, besides the steps",
        "loop, start and end",
    }
    total = float(text.split(" s a run, ")[1].split(" ms")[0])
    assert sum(rows.values()) == pytest.approx(total, abs=0.003) and all(v >= 0 for v in rows.values())  # 3 decimals


def test_the_turn_gap_bins_runs_by_how_much_further_one_stimulated_robot_turns():
    from dev.turn_gap import table, tally, turn_deg

    vectors = [(5.0, 5.0), (5.0, -5.0)]  # +-45 degrees, the paper's stimulus (eq. 19-20)
    assert turn_deg(62.0, vectors[0]) == pytest.approx(17.0) and turn_deg(62.0, vectors[1]) == pytest.approx(107.0)
    assert turn_deg(-170.0, vectors[0]) == pytest.approx(145.0)  # the short way round
    runs = [
        {"flock_heading_at_t_on_deg": "0", "split": "True", "outcome": "split", "recruits_at_t_off": "5-5"},
        {
            "flock_heading_at_t_on_deg": "62",
            "split": "False",
            "outcome": "a lone robot",
            "recruits_at_t_off": "1-9",
        },  # the robot at +45 turns 17 degrees, less, and is left alone
        {
            "flock_heading_at_t_on_deg": "-100",
            "split": "False",
            "outcome": "a lone robot",
            "recruits_at_t_off": "1-9",
        },  # here the one at +45 turns further (145 against 55) and is the one alone
        {"flock_heading_at_t_on_deg": "40", "split": "False", "outcome": "one flock", "recruits_at_t_off": "5-4"},
    ]
    counts, lone, less = tally(runs, vectors)
    assert counts[(0.0, 30.0)] == [1, 1, 0] and counts[(60.0, 89.9)] == [1, 0, 0]  # 40: turns 5 and 85
    assert counts[(89.9, 180.1)] == [2, 0, 2] and (lone, less) == (2, 1)
    text = table(counts, lone, less)
    assert "| 0-30 | 1 | 1 (100 %) | 0 |" in text and "| 30-60 | 0 | | |" in text
    assert text.endswith("the lone robot is the one that turns less in 1 of 2 runs")


def test_the_soft_edge_of_the_neighbourhood_is_the_table_of_docs_robustness(capsys):
    from pathlib import Path

    from dev.soft_edge import main, share_within

    assert share_within("paper", 0.2, 0.4, 1) == (1.0, 1.0) and share_within("paper", 0.6, 0.4, 1) == (0.0, 0.0)
    near, far = share_within("real_board", 0.2, 0.4, 5), share_within("real_board", 0.8, 0.4, 5)
    assert near[1] > near[0] > 0.5 > far[0] > far[1] > 0.0  # a soft edge; the median sharpens it
    assert main(["--radius", "0.4", "--window", "5"]) == 0
    page = (Path(__file__).parents[2] / "docs" / "robustness.md").read_text()
    assert capsys.readouterr().out in page


def test_the_real_board_reads_a_close_neighbour_short_and_an_upper_quantile_lifts_it(capsys):
    import numpy as np

    from dev.close_reading import main, window_gaps

    median, upper = np.median(window_gaps("paper", 5.0, 24, 0.7), axis=1)
    assert median == pytest.approx(5.0, abs=0.2) and median < upper < 5.5  # Table 1's board: as it is
    median, upper = np.median(window_gaps("real_board", 5.0, 24, 0.7), axis=1)
    assert median < 4.0 < upper  # the real board's median reads short, its 0.7-quantile beyond
    assert main(["--window", "24", "--quantile", "0.7"]) == 0
    page = Path(__file__).parents[2] / "studies" / "ablate" / "robust_range_quantile" / "README.md"
    assert capsys.readouterr().out in page.read_text()


def test_the_criterion_radius_judges_one_run_at_r_and_at_the_boards_reach(tmp_path):
    from dev.criterion_radius import verdicts

    at_r, at_reach = verdicts("paper", "paper", 0, tmp_path)  # the paper's robot: its reach is R, one verdict
    assert at_r == at_reach


def test_the_unsettled_robot_is_the_one_that_turns_most_over_the_last_10_s():
    import numpy as np

    from dev.unsettled import least_settled

    dt = 0.064
    omega = np.zeros((400, 3))
    omega[:-157, 0] = 5.0  # robot 0 spun before the window of the last 10 s (156 ticks): not counted
    omega[-156:, 2] = np.tile([0.3, -0.3], 78)  # robot 2 jitters inside it, its mean |w| 0.3
    omega[-156:, 1] = 0.1
    robot, per_robot = least_settled(omega, dt)
    assert robot == 2 and per_robot.tolist() == pytest.approx([0.0, 0.1, 0.3])


def test_the_paired_reading_counts_the_seeds_that_split_with_one_preset_only(tmp_path, capsys):
    from dev.paired import main, sign_test

    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    a.write_text("seed,split,scenario\n1,True,paper\n2,True,paper\n3,False,paper\n1,False,real_board\n")
    b.write_text("seed,split\n1,False\n2,True\n3,False\n")
    main(["--pair", f"{a}:scenario=paper", str(b)])
    out = capsys.readouterr().out
    assert "| 2/3 | 1/3 | 1 | 0 |" in out and "p = 1.000" in out
    assert sign_test(0, 6) == pytest.approx(2 / 64) and sign_test(0, 0) == 1.0
    b2 = tmp_path / "b2.csv"
    b2.write_text("seed,split\n1,False\n2,True\n")
    bad = [
        (["--pair", str(a), str(b)], "seed 1 twice"),  # unfiltered: the rows of two cells
        (["--pair", f"{a}:scenario=paper", str(b2)], "other seeds"),
        (["--pair", f"{a}:condition=t40", str(b)], "no column 'condition'"),
        (["--pair", str(tmp_path / "none.csv"), str(b)], "No such file"),
    ]
    for argv, message in bad:  # one line and exit 2, as argparse ends a bad argument
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 2 and message in capsys.readouterr().err


def test_the_cascade_table_counts_the_robots_paired_before_t_on_in_unaligned_runs(tmp_path, capsys):
    from dev.cascade import main

    f = tmp_path / "r.csv"
    f.write_text("c,paired_before_t_on,check_aligned_single_group_at_t_on\na,2,True\na,4,True\na,20,False\nb,0,True\n")
    main([str(f), "--by", "c"])
    out = capsys.readouterr().out
    assert "| a | 3 | 1 | 3 | 20 |" in out and "| b | 1 | 0 | 0 | - |" in out
    with pytest.raises(SystemExit) as e:
        main([str(f), "--by", "condition"])
    assert e.value.code == 2 and "no column 'condition'" in capsys.readouterr().err


def test_the_chains_tool_refuses_seeds_out_of_order(capsys):
    from dev.chains import main

    with pytest.raises(SystemExit) as e:
        main(["--seeds", "9", "3"])
    assert e.value.code == 2 and "--seeds 9 3" in capsys.readouterr().err

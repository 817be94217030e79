"""The world compiles its kernels before a distributed run begins, not in its first tick."""

from __future__ import annotations

import subprocess
import sys


def test_warm_up_compiles_every_kernel_a_tick_runs():
    # a fresh interpreter, so that no earlier test has compiled them; the cache may load them, which is the point
    code = (
        "from swarmsplit.world.sim import warm_up; warm_up(); from swarmsplit.world import kernels; "
        "from swarmsplit.bus_schema import rx_batch; "
        "fns = [kernels.board_two, kernels.close_pairs, kernels.resolve_contacts, kernels.component_labels, "
        "rx_batch.write_rx]; missing = [f.__name__ for f in fns if not f.signatures]; "
        "print(missing); raise SystemExit(1 if missing else 0)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr

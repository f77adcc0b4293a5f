"""Timing goal: ``heli2dof identify`` with six free parameters on a 60 s log
at 500 Hz takes at most 5 s, process start included, compilation cache warm.

The log is ``heli2dof excite``'s dry run (LQR+I on multisines, encoder angles) on a
plant whose six free parameters differ from the manual's. Each repeat is a new
process running the whole command (import, read the CSV, the multi-start fit with
its default four starts, all four outputs and their figures). The same run also
times a new process that only imports the command (the floor every command pays) and
reports the ratio, and the child's CPU time, which a loaded machine does not inflate.

Run: ``python benchmarks/bench_identify.py``.
"""

from __future__ import annotations

import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

FREE = "J_pitch_kg_m2,J_yaw_kg_m2,K_pp_Nm_V,K_yy_Nm_V,B_pitch_Nms_rad,B_yaw_Nms_rad"
PLANT = {"J_pitch_kg_m2": 0.046, "J_yaw_kg_m2": 0.036, "K_pp_Nm_V": 0.17, "K_yy_Nm_V": 0.085,
         "B_pitch_Nms_rad": 0.95, "B_yaw_Nms_rad": 0.26}  # fmt: skip
REPEATS = 5
GOAL_S = 5.0


def timed(cmd: list[str]) -> tuple[float, float]:
    """Wall time and the child's CPU time (user + system) of one command (s)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def main() -> None:
    heli = [sys.executable, "-m", "heli2dof"]
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        base = root / "plant.toml"
        base.write_text("[plant]\n" + "".join(f"{k} = {v}\n" for k, v in PLANT.items()))
        subprocess.run([*heli, "excite", "--scenario", str(base), "--out", str(root / "ex")],
                       check=True, capture_output=True)  # fmt: skip
        log = root / "ex" / "trajectory.csv"
        cmd = [*heli, "identify", str(log), "--free", FREE, "--out", str(root / "id")]
        timed(cmd)  # warm the compilation cache
        runs = [timed(cmd) for _ in range(REPEATS)]
        floor = [timed([sys.executable, "-c", "import heli2dof.cli"]) for _ in range(REPEATS)]
    wall = statistics.median(r[0] for r in runs)
    cpu = statistics.median(r[1] for r in runs)
    start = statistics.median(r[0] for r in floor)
    print(f"heli2dof identify, 6 free parameters, 60 s log at 500 Hz (30000 samples), "
          f"median of {REPEATS} new processes, cache warm, {os.cpu_count()} cores:")  # fmt: skip
    print(f"  wall {wall:.2f} s (best {min(r[0] for r in runs):.2f} s), CPU {cpu:.2f} s, "
          f"goal <= {GOAL_S:g} s: {'met' if wall <= GOAL_S else 'NOT met'}")  # fmt: skip
    print(f"  process start alone (import heli2dof.cli): {start:.2f} s; "
          f"ratio identify / start {wall / start:.1f}")  # fmt: skip


if __name__ == "__main__":
    main()

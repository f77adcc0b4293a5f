"""MPC: per-sample solve time at Ts = 10 ms, compiled box QP against OSQP.

The issue's goal: the solve takes at most Ts / 4 = 2.5 ms per sample. Each solver runs
the same closed loop (the 60 s square-wave scenario below, which starts on the stop at
-40 deg and saturates the pitch motor, so the QP's limits are active) and every
``step`` is timed; the table gives the median and the worst over the samples whose QP
had an active limit (the others take the unconstrained minimiser, a matrix product),
and the ratio of the two solvers measured in the same run. Times are the thread's CPU
time (``time.thread_time``): on a shared machine the wall clock of one sample also
counts the time the process waits for a core, which says nothing about the solver.
Both solvers are checked to give the same trajectory.

Run: ``.venv/bin/python benchmarks/bench_mpc.py``
"""

from __future__ import annotations

import time

import numpy as np

from heli2dof import parse_scenario
from heli2dof.controllers.mpc import MPC
from heli2dof.engine.loop import ClosedLoop

TS = 0.01
SCENARIO = {
    "duration_s": 60.0,
    "sample_time_s": TS,
    "reference": {
        "pitch": {"shape": "square", "amplitude_deg": 25.0, "period_s": 10.0},
        "yaw": {"shape": "square", "amplitude_deg": 60.0, "period_s": 15.0},
    },
    "controller": {"class": "mpc"},
}


class Timed(MPC):
    """MPC that records the wall time of each step and whether its QP was constrained."""

    def reset(self, context) -> None:
        super().reset(context)
        self.times, self.constrained, self.most_iterations = [], [], 0

    def step(self, t_s, y, ref):
        t0 = time.thread_time()
        v = super().step(t_s, y, ref)
        self.times.append(time.thread_time() - t0)
        self.constrained.append(self.iterations > 0)
        self.most_iterations = max(self.most_iterations, self.iterations)
        return v


def run(solver: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from heli2dof.controllers.registry import register

    register("mpc_timed", Timed)
    scenario = dict(SCENARIO, controller={"class": "mpc_timed", "options": {"solver": solver}})
    loop = ClosedLoop(parse_scenario(scenario))
    loop.run()
    c = loop.controller
    print(f"{solver}: at most {c.most_iterations} iterations in a sample")
    return np.array(c.times), np.array(c.constrained), loop.result().x


def main() -> None:
    for solver in ("box", "osqp"):  # warm: compile and import once
        run(solver)
    rows = {}
    for solver in ("box", "osqp"):
        times, constrained, x = run(solver)
        rows[solver] = (times, constrained, x)
    budget = TS / 4
    print(f"MPC at Ts = {TS * 1e3:g} ms, budget Ts/4 = {budget * 1e3:g} ms per sample")
    print("| solver | constrained samples | median (ms) | worst (ms) | worst / budget |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for solver, (times, constrained, _) in rows.items():
        t = times[constrained]
        print(
            f"| {solver} | {constrained.sum()} of {constrained.size} | "
            f"{np.median(t) * 1e3:.3f} | {t.max() * 1e3:.3f} | {t.max() / budget:.2f} |"
        )
    box, osqp = rows["box"], rows["osqp"]
    both = box[1] & osqp[1]
    ratio = np.median(osqp[0][both]) / np.median(box[0][both])
    print(f"OSQP / box median time on the same constrained samples: {ratio:.1f}")
    print(f"largest pitch difference between the two runs: "
          f"{np.degrees(np.max(np.abs(box[2][:, 0] - osqp[2][:, 0]))):.2e} deg")  # fmt: skip
    worst = box[0].max()  # every sample, constrained or not
    verdict = "met" if worst <= budget else "NOT MET"
    print(
        f"goal for the default solver (box), worst of all samples {worst * 1e3:.3f} ms: {verdict}"
    )


if __name__ == "__main__":
    main()

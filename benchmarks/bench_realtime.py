"""Timing of the real-time loop: 500 Hz and 2 kHz against a virtual helicopter on loopback.

Each configuration runs ``heli2dof hil`` for ``--seconds`` (10 s by default) against a
fresh ``heli2dof virtual-heli``, both as child processes, first with ordinary
scheduling and then, where the process may, under ``SCHED_FIFO`` (``--rt-priority
50`` for both). Before each, the same pacing with one UDP round trip to a bare echo
process and nothing else measures the machine's floor at that moment: the loop's
figures are to be read against it. The figures come from each run's ``timing.json``
(with the timeout and the watchdog at 2 s, so that a stall is measured rather than
stopping the run); the goal at 500 Hz is fewer than 0.5 % missed deadlines and a
p99 jitter under 0.5 ms. Each row also gives how busy the whole machine was during
the run (all processes, ours included) and the share of time the host took the
virtual CPUs away ("stolen", from ``/proc/stat``). The table is printed and written
into ``docs/realtime.md`` between its benchmark markers.

    python benchmarks/bench_realtime.py [--seconds 10] [--repeat 1] [--no-docs]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from docs_table import write_between

from heli2dof.boards.process import VirtualHeliProcess

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "realtime.md"
START, END = "<!-- bench:start -->", "<!-- bench:end -->"

SCENARIO = """
duration_s = 60.0
step_s = {step}
sample_time_s = {ts}
initial = {{ pitch_deg = 0.0 }}
reference.pitch = {{ shape = "sine", amplitude_deg = 5.0, period_s = 4.0 }}
controller = {{ pitch = "aibs", yaw = "lqr" }}
"""
"""The loop under test: adaptive backstepping pitch, LQR yaw, the pitch swinging gently."""

GOAL_MISSED = 0.005
GOAL_P99_S = 0.5e-3


def may_use_fifo() -> bool:
    """Whether this process may switch to SCHED_FIFO (tried on a child, not on us)."""
    probe = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))"
    return subprocess.run([sys.executable, "-c", probe], capture_output=True).returncode == 0


def cpu_ticks() -> tuple[int, int, int]:
    """Busy, stolen and total CPU ticks of the machine so far (``/proc/stat``; zeros elsewhere)."""
    try:
        fields = [int(v) for v in Path("/proc/stat").read_text().split("\n")[0].split()[1:]]
    except OSError:
        return 0, 0, 0
    idle = fields[3] + fields[4]
    steal = fields[7] if len(fields) > 7 else 0
    return sum(fields) - idle - steal, steal, sum(fields)


def run_one(folder: Path, hz: int, seconds: float, priority: int) -> dict:
    """One run; returns its timing.json, the configuration and the machine's CPU use."""
    ts = 1.0 / hz
    path = folder / f"bench_{hz}.toml"
    path.write_text(SCENARIO.format(step=min(ts, 0.001), ts=ts))
    out = folder / f"out_{hz}_{priority}"
    prio = ["--rt-priority", str(priority)]
    with VirtualHeliProcess(["--scenario", str(path), "--watchdog-ms", "2000", *prio]) as heli:
        before = cpu_ticks()
        done = subprocess.run(
            [sys.executable, "-m", "heli2dof", "hil", str(path), "--board", heli.url]
            + ["--out", str(out), "--duration", str(seconds), "--timeout-ms", "2000", *prio],
            capture_output=True,
            text=True,
        )
        busy, steal, total = (b - a for a, b in zip(before, cpu_ticks(), strict=True))
    if not (out / "timing.json").exists():
        raise SystemExit(f"run at {hz} Hz failed: {done.stderr.strip()}")
    timing = json.loads((out / "timing.json").read_text())  # also of a run an interlock stopped
    share = {"busy": busy / total, "steal": steal / total} if total else {}
    return {"hz": hz, "priority": priority, "cpu": share, **timing}


ECHO = """
import os, socket, sys
if int(sys.argv[1]):
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(sys.argv[1])))
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("127.0.0.1", 0))
print(s.getsockname()[1], flush=True)
while True:
    data, addr = s.recvfrom(64)
    if data == b"q":
        break
    s.sendto(data, addr)
"""


def run_floor(hz: int, seconds: float, priority: int) -> dict:
    """The machine's floor: the same pacing and one UDP round trip to a bare echo process.

    No heli2dof in the loop, no plant, no controller, no log: what any loop on this
    machine gets at this moment, measured with the runner's definitions.
    """
    from heli2dof.boards.base import Pacer, set_realtime_priority
    from heli2dof.boards.session import LoopTiming

    echo = subprocess.Popen(
        [sys.executable, "-c", ECHO, str(priority)], stdout=subprocess.PIPE, text=True
    )
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.connect(("127.0.0.1", int(echo.stdout.readline())))
    sock.settimeout(5.0)
    if priority:
        set_realtime_priority(priority)
    n = round(seconds * hz)
    timing, pacer = LoopTiming(1.0 / hz, n), Pacer(1.0 / hz)
    before = cpu_ticks()
    for _ in range(n):
        pacer.wait()
        sock.send(b"x")
        sock.recv(64)
        now = time.perf_counter()
        timing.record(now, now)
    busy, steal, total = (b - a for a, b in zip(before, cpu_ticks(), strict=True))
    if priority:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    sock.send(b"q")
    echo.wait()
    share = {"busy": busy / total, "steal": steal / total} if total else {}
    return {"hz": hz, "priority": priority, "cpu": share, "floor": True, **timing.summary()}


def table(results: list[dict]) -> str:
    head = (
        "| round | loop | rate | scheduling | samples | missed | missed % | jitter p50 "
        "| jitter p99 | jitter max | compute p50 | compute p99 | CPU busy / stolen "
        "| 500 Hz goal |\n" + "| --- " * 14 + "|\n"
    )
    lines = []
    for r in results:
        frac = r["deadlines_missed"] / r["samples"]
        goal = ""
        if r["hz"] == 500 and not r.get("floor"):
            ok = frac < GOAL_MISSED and r["jitter_p99_s"] < GOAL_P99_S
            goal = "met" if ok else "not met"
        if r.get("stop_reason"):
            goal += f" (stopped: {r['stop_reason']})"
        sched = f"SCHED_FIFO {r['priority']}" if r["priority"] else "ordinary"
        what = "floor (pacing + UDP echo)" if r.get("floor") else "heli2dof hil"
        c = r["cpu"]
        cpu = f"{100 * c['busy']:.0f} % / {100 * c['steal']:.1f} %" if c else "n/a"
        lines.append(
            f"| {r['round']} | {what} | {r['hz']} Hz | {sched} | {r['samples']} "
            f"| {r['deadlines_missed']} "
            f"| {100 * frac:.2f} | {r['jitter_p50_s'] * 1e3:.3f} ms "
            f"| {r['jitter_p99_s'] * 1e3:.3f} ms | {r['jitter_max_s'] * 1e3:.2f} ms "
            f"| {r['compute_p50_s'] * 1e6:.0f} us | {r['compute_p99_s'] * 1e6:.0f} us "
            f"| {cpu} | {goal} |"
        )
    return head + "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--repeat", type=int, default=1, help="rounds of every configuration")
    parser.add_argument("--no-docs", action="store_true", help="print only")
    args = parser.parse_args()
    priorities = [0, 50] if may_use_fifo() else [0]
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for round_ in range(1, args.repeat + 1):
            for priority in priorities:
                results.append({"round": round_, **run_floor(500, args.seconds, priority)})
                print(json.dumps(results[-1]))
                for hz in (500, 2000):
                    results.append(
                        {"round": round_, **run_one(Path(tmp), hz, args.seconds, priority)}
                    )
                    print(json.dumps(results[-1]))
    load = os.getloadavg()
    text = (
        f"Measured {time.strftime('%Y-%m-%d')} with `python benchmarks/bench_realtime.py "
        f"--seconds {args.seconds:g} --repeat {args.repeat}` on this project's machine "
        f"({os.cpu_count()} cores, "
        f"{platform.system()} {platform.release()}, load average {load[0]:.2f} at the end, "
        f"shared with other work): {args.seconds:g} s per row, AIBS pitch + LQR yaw, "
        "runner and virtual helicopter as separate processes on loopback.\n\n" + table(results)
    )
    print(text)
    if not args.no_docs:
        write_between(DOC, START, END, text)


if __name__ == "__main__":
    main()

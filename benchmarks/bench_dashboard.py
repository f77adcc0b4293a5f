"""What ``hil --dashboard`` costs the real-time loop: the same run with and without it.

In one invocation, rounds of two runs each: ``heli2dof hil`` at 500 Hz for
``--seconds`` against a fresh ``heli2dof virtual-heli`` (both child processes, the
scenario of ``bench_realtime.py``), once plain and once with ``--dashboard`` and a
headless Chromium (Debian's, via Playwright) showing the live page the whole time,
polling it every 25 ms. The order alternates between rounds, so a drift of the
machine's load does not favour one side. Each row gives the run's ``timing.json``
figures, the page's update rate (answered polls per second, and polls that brought
new samples), and how busy the machine was. Before the rounds, the loop's own cost
of the dashboard is timed directly: :meth:`LiveStatus.publish` plus
:meth:`LiveStatus.stop_requested`, the two calls the runner makes per sample. The
table is printed and written into ``docs/explorer.md`` between its benchmark markers.

    python benchmarks/bench_dashboard.py [--seconds 10] [--repeat 3] [--no-docs]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_realtime import SCENARIO, cpu_ticks
from docs_table import write_between

from heli2dof.boards.process import VirtualHeliProcess
from heli2dof.engine.result import CSV_COLUMNS
from heli2dof.explore import chromium
from heli2dof.explore.live import LiveStatus

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "explorer.md"
START, END = "<!-- bench-dashboard:start -->", "<!-- bench-dashboard:end -->"


def feed_cost_us(n: int = 200_000) -> float:
    """Microseconds per sample of the runner's two dashboard calls."""
    status = LiveStatus.create(n, 0.002)
    row = np.arange(len(CSV_COLUMNS), dtype=float)
    t0 = time.perf_counter()
    for k in range(n):
        if status.stop_requested():
            break
        status.publish(k, 1.0, 2.0, row)
    cost = (time.perf_counter() - t0) / n * 1e6
    status.close(remove=True)
    return cost


def run(folder: Path, seconds: float, dashboard: bool, context) -> dict:
    path = folder / "bench.toml"
    path.write_text(SCENARIO.format(step=0.001, ts=0.002))
    out = folder / f"out_{dashboard}_{time.monotonic_ns()}"
    command = [sys.executable, "-m", "heli2dof", "hil", str(path), "--out", str(out)]
    command += ["--duration", str(seconds), "--timeout-ms", "2000"]
    page = None
    with VirtualHeliProcess(["--scenario", str(path), "--watchdog-ms", "2000"]) as heli:
        command += ["--board", heli.url] + (["--dashboard"] if dashboard else [])
        before = cpu_ticks()
        proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        if dashboard:
            url = re.search(r"(http://\S+)", proc.stdout.readline()).group(1)
            page = context.new_page()
            page.goto(url)
        stdout, stderr = proc.communicate()
        busy, steal, total = (b - a for a, b in zip(before, cpu_ticks(), strict=True))
    if not (out / "timing.json").exists():
        raise SystemExit(f"run failed: {stderr.strip()}")
    timing = json.loads((out / "timing.json").read_text())
    timing["cpu"] = {"busy": busy / total, "steal": steal / total} if total else {}
    if page is not None:
        polls = page.evaluate("live.polls.length")  # answered in the last 2 s of the page
        timing["updates"] = page.evaluate("live.updates")
        timing["rate"] = polls / 2.0
        page.close()
    timing["dashboard"] = dashboard
    return timing


def table(results: list[dict], seconds: float) -> str:
    head = (
        "| round | dashboard | samples | missed | missed % | jitter p50 | jitter p99 "
        "| jitter max | compute p50 | compute p99 | page updates | CPU busy / stolen |\n"
        + "| --- " * 12
        + "|\n"
    )
    lines = []
    for r in results:
        frac = r["deadlines_missed"] / r["samples"]
        c = r["cpu"]
        cpu = f"{100 * c['busy']:.0f} % / {100 * c['steal']:.1f} %" if c else "n/a"
        page = (
            f"{r['updates'] / seconds:.1f}/s with samples ({r['rate']:.0f}/s at the end)"
            if r["dashboard"]
            else ""
        )
        lines.append(
            f"| {r['round']} | {'with' if r['dashboard'] else 'without'} | {r['samples']} "
            f"| {r['deadlines_missed']} | {100 * frac:.2f} "
            f"| {r['jitter_p50_s'] * 1e3:.3f} ms | {r['jitter_p99_s'] * 1e3:.3f} ms "
            f"| {r['jitter_max_s'] * 1e3:.2f} ms | {r['compute_p50_s'] * 1e6:.0f} us "
            f"| {r['compute_p99_s'] * 1e6:.0f} us | {page} | {cpu} |"
        )
    return head + "\n".join(lines) + "\n"


def medians(results: list[dict]) -> str:
    out = []
    for side in (False, True):
        rs = [r for r in results if r["dashboard"] is side]
        missed = np.median([100 * r["deadlines_missed"] / r["samples"] for r in rs])
        p99 = np.median([r["jitter_p99_s"] * 1e3 for r in rs])
        p50 = np.median([r["jitter_p50_s"] * 1e3 for r in rs])
        c99 = np.median([r["compute_p99_s"] * 1e6 for r in rs])
        out.append(
            f"{'with' if side else 'without'} the dashboard: missed {missed:.2f} %, jitter p50 "
            f"{p50:.3f} ms, p99 {p99:.3f} ms, compute p99 {c99:.0f} us"
        )
    return "Medians over the rounds: " + "; ".join(out) + "."


def main() -> None:
    from playwright.sync_api import sync_playwright

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--repeat", type=int, default=3, help="rounds (each: with and without)")
    parser.add_argument("--no-docs", action="store_true", help="print only")
    args = parser.parse_args()
    cost = feed_cost_us()
    print(f"publish + stop_requested: {cost:.2f} us per sample", flush=True)
    results = []
    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as pw:
        context = chromium.launch(pw, Path(tmp) / "profile", 1300, 700)
        for round_ in range(1, args.repeat + 1):
            order = (False, True) if round_ % 2 else (True, False)
            for dashboard in order:
                results.append(
                    {"round": round_, **run(Path(tmp), args.seconds, dashboard, context)}
                )
                print(json.dumps(results[-1]), flush=True)
        context.close()
    load = os.getloadavg()
    text = (
        f"Measured {time.strftime('%Y-%m-%d')} with `python benchmarks/bench_dashboard.py "
        f"--seconds {args.seconds:g} --repeat {args.repeat}` on this project's machine "
        f"({os.cpu_count()} cores, {platform.system()} {platform.release()}, load average "
        f"{load[0]:.2f} at the end, shared with other work): 500 Hz, {args.seconds:g} s per "
        "row, AIBS pitch + LQR yaw, runner, virtual helicopter, dashboard and Chromium as "
        f"separate processes on loopback. The runner's two calls per sample cost "
        f"{cost:.2f} us (timed over 200 000 samples).\n\n"
        + table(results, args.seconds)
        + "\n"
        + medians(results)
        + "\n"
    )
    print(text)
    if not args.no_docs:
        write_between(DOC, START, END, text)


if __name__ == "__main__":
    main()

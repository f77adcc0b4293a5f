"""Round trip of ``heli2dof explore``: from a slider's input event to the redrawn plots.

For each scenario below, ``heli2dof explore SCENARIO --no-browser`` runs as its own
process and a headless Chromium (Debian's, driven by Playwright) opens the page and
clicks a slider (``controller.backstepping.c1``, at ``--changes`` positions along its
track), waiting after each click until the answer is drawn. The page itself times
each change: ``performance.now()`` at the input event to the first animation frame
after the four plots, the metrics table, the form and the helicopter view were
redrawn with the new run (``explorer.roundTrips``), and it records the server's share
(validate, simulate, encode) and the simulation's alone. The first two changes of
each scenario are dropped (the browser's first layout). The goal: at most 150 ms for
a 60 s run. The table is printed and written into ``docs/explorer.md`` between its
benchmark markers.

    python benchmarks/bench_explore.py [--changes 30] [--no-docs]
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from docs_table import write_between

from heli2dof.explore import chromium

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "explorer.md"
START, END = "<!-- bench-explore:start -->", "<!-- bench-explore:end -->"
GOAL_MS = 150.0

FAST = 'duration_s = 60.0\nsample_time_s = {ts}\n[controller]\npitch = "ibs"\n'

CASES = {
    "defaults (60 s, Ts 50 ms)": "",
    "fig09_aibs_square (60 s, Ts 50 ms, mass step)": "fig09_aibs_square",
    "60 s at Ts 2 ms (30 000 samples)": FAST.format(ts=0.002),
    "60 s at Ts 1 ms (60 000 samples)": FAST.format(ts=0.001),
}
"""Label -> a shipped name, TOML text, or "" for the defaults."""


def start_explorer(scenario: str, folder: Path) -> tuple[subprocess.Popen, str]:
    args = []
    if scenario and "\n" in scenario:
        path = folder / "case.toml"
        path.write_text(scenario)
        args = [str(path)]
    elif scenario:
        args = [scenario]
    proc = subprocess.Popen(
        [sys.executable, "-m", "heli2dof", "explore", *args, "--no-browser"],
        stdout=subprocess.PIPE,
        text=True,
    )
    line = proc.stdout.readline()
    match = re.search(r"(http://\S+)", line)
    if match is None:
        proc.kill()
        raise SystemExit(f"explore did not start: {line!r}")
    return proc, match.group(1)


def measure(page, url: str, changes: int) -> list[dict]:
    page.goto(url)
    wait = "explorer.runs >= {} && !explorer.busy && !explorer.pending"
    page.wait_for_function(wait.format(1), timeout=60000)
    slider = page.locator('.row[data-key="controller.backstepping.c1"] input.slider')
    slider.scroll_into_view_if_needed()
    box = slider.bounding_box()
    for i in range(changes + 2):
        runs = page.evaluate("explorer.runs")
        f = 0.3 + 0.4 * ((i * 0.618) % 1.0)  # positions spread along the middle of the track
        page.mouse.click(box["x"] + f * box["width"], box["y"] + box["height"] / 2)
        page.wait_for_function(wait.format(runs + 1), timeout=60000)
        time.sleep(0.05)
    return page.evaluate("explorer.roundTrips")[3:]  # the page's first run and two changes


def summary(values: list[float]) -> str:
    a = np.asarray(values)
    return f"{np.median(a):.0f} / {np.percentile(a, 95):.0f} / {a.max():.0f}"


def main() -> None:
    from playwright.sync_api import sync_playwright

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--changes", type=int, default=30)
    parser.add_argument("--no-docs", action="store_true", help="print only")
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as pw:
        context = chromium.launch(pw, Path(tmp) / "profile")
        for label, scenario in CASES.items():
            proc, url = start_explorer(scenario, Path(tmp))
            try:
                trips = measure(context.new_page(), url, args.changes)
            finally:
                proc.terminate()
                proc.wait()
            ms = [t["ms"] for t in trips]
            p95 = float(np.percentile(ms, 95))
            server = summary([t["server_ms"] for t in trips])
            rows.append(
                f"| {label} | {len(ms)} | {summary(ms)} | {server} "
                f"| {summary([t['simulate_ms'] for t in trips])} "
                f"| {'met' if p95 <= GOAL_MS else 'not met'} |"
            )
            print(rows[-1], flush=True)
        context.close()
    load = os.getloadavg()
    text = (
        f"Measured {time.strftime('%Y-%m-%d')} with `python benchmarks/bench_explore.py "
        f"--changes {args.changes}` on this project's machine ({os.cpu_count()} cores, "
        f"{platform.system()} {platform.release()}, load average {load[0]:.2f} at the end, "
        "shared with other work): server and headless Chromium on the same machine. "
        "Times in ms as median / p95 / max; the goal is judged on the p95.\n\n"
        "| scenario | changes | round trip | server (validate + simulate + encode) "
        "| simulation | goal (p95 <= 150 ms) |\n| --- | --- | --- | --- | --- | --- |\n"
        + "\n".join(rows)
        + "\n"
    )
    print(text)
    if not args.no_docs:
        write_between(DOC, START, END, text)


if __name__ == "__main__":
    main()

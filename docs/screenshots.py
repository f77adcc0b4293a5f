"""Make docs/explorer.png and docs/dashboard.png with headless Chromium (Playwright).

The explorer: Fig. 9's scenario at the paper's 50 ms sample time, pinned, then at
2 ms; the time cursor after the mass step. The dashboard: a gentle 500 Hz run against
a virtual helicopter, a few seconds in.

    python docs/screenshots.py
"""

from __future__ import annotations

import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from playwright.sync_api import sync_playwright

from heli2dof.boards.process import VirtualHeliProcess
from heli2dof.explore import chromium

DOCS = Path(__file__).resolve().parent
GENTLE = """
duration_s = 60.0
sample_time_s = 0.002
[initial]
pitch_deg = 0.0
[reference.pitch]
shape = "square"
amplitude_deg = 8.0
period_s = 6.0
[reference.yaw]
shape = "sine"
amplitude_deg = 20.0
period_s = 8.0
"""


def url_of(proc: subprocess.Popen) -> str:
    return re.search(r"(http://\S+)", proc.stdout.readline()).group(1)


def settle(page) -> None:
    page.wait_for_function("explorer.runs > 0 && !explorer.busy && !explorer.pending")


def explorer(context) -> None:
    command = [sys.executable, "-m", "heli2dof", "explore", "fig09_aibs_square", "--no-browser"]
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, text=True)
    try:
        page = context.new_page()
        page.goto(url_of(proc))
        settle(page)
        page.click("#pin")
        runs = page.evaluate("explorer.runs")
        box = page.locator('.row[data-key="sample_time_s"] input.value')
        box.fill("0.002")
        box.press("Enter")
        page.wait_for_function(f"explorer.runs > {runs} && !explorer.busy")
        page.locator("#time").fill("33")
        time.sleep(0.3)
        page.screenshot(path=DOCS / "explorer.png")
    finally:
        proc.terminate()
        proc.wait()


def dashboard(context, folder: Path) -> None:
    path = folder / "gentle.toml"
    path.write_text(GENTLE)
    with VirtualHeliProcess(["--scenario", str(path), "--watchdog-ms", "2000"]) as heli:
        command = [sys.executable, "-m", "heli2dof", "hil", str(path), "--board", heli.url]
        command += ["--out", str(folder / "live"), "--dashboard", "--timeout-ms", "2000"]
        proc = subprocess.Popen(command, stdout=subprocess.PIPE, text=True)
        try:
            page = context.new_page()
            page.goto(url_of(proc))
            time.sleep(9)
            page.screenshot(path=DOCS / "dashboard.png")
            page.click("#stop")
        finally:
            proc.wait(30)


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as pw:
        context = chromium.launch(pw, Path(tmp) / "profile", 1400, 900)
        explorer(context)
        context.set_default_timeout(30000)
        dashboard(context, Path(tmp))
        context.close()


if __name__ == "__main__":
    main()

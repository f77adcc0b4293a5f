"""Debian's headless Chromium under Playwright: what the browser tests, the benchmarks
and ``docs/screenshots.py`` drive the pages with.

Playwright's own browser download does not work on the project's machines, so the
system's Chromium is used through ``executable_path`` (``.ci/run`` installs Debian's
``chromium`` when it runs as root). Playwright is a test dependency, not the package's.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Any

FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)
"""Chromium's flags: headless, no sandbox (root in CI), no network of its own."""


def executable() -> str | None:
    """The system Chromium: ``$HELI2DOF_CHROMIUM``, else ``chromium`` on the PATH."""
    given = os.environ.get("HELI2DOF_CHROMIUM")
    if given:
        return given
    return shutil.which("chromium") or shutil.which("chromium-browser")


def launch(playwright: Any, profile: str | Path, width: int = 1400, height: int = 950) -> Any:
    """A persistent Playwright context of the system Chromium with a fresh ``profile``.

    The pages' Content-Security-Policy is bypassed: Playwright's waits evaluate
    strings, and a check that a page loads nothing from elsewhere must see the
    attempt, which the policy would otherwise block before any request is made.

    Raises
    ------
    FileNotFoundError
        When there is no Chromium (see :func:`executable`).
    """
    path = executable()
    if path is None:
        raise FileNotFoundError("no Chromium: apt-get install chromium, or set HELI2DOF_CHROMIUM")
    return playwright.chromium.launch_persistent_context(
        str(profile),
        executable_path=path,
        headless=True,
        args=list(FLAGS),
        viewport={"width": width, "height": height},
        accept_downloads=True,
        bypass_csp=True,
    )

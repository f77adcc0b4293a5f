"""Start ``heli2dof virtual-heli`` as a child process from Python (tests, benchmarks, scripts).

>>> with VirtualHeliProcess(["--scenario", "my.toml"]) as heli:  # doctest: +SKIP
...     print(heli.url)        # virtual://127.0.0.1:PORT, a free port
...     print(heli.status())   # a status query: plant time, counts, last command
"""

from __future__ import annotations

import re
import subprocess
import sys
from collections.abc import Sequence

from heli2dof.boards import protocol as P
from heli2dof.boards.virtual_board import VirtualBoard

_READY = re.compile(r"--board (virtual://([\d.]+):(\d+))$")


class VirtualHeliProcess:
    """``python -m heli2dof virtual-heli --port 0 ARGS`` in a child process.

    Parameters
    ----------
    args : sequence of str
        Further options of ``heli2dof virtual-heli`` (``--scenario``, ``--loss``, ...).
    """

    def __init__(self, args: Sequence[str] = ()) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "heli2dof", "virtual-heli", "--port", "0", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.stderr_text = ""
        line = self.proc.stdout.readline().strip()  # the ready line, or "" if it exited
        match = _READY.search(line)
        if match is None:
            self.stop()
            raise RuntimeError(f"virtual-heli did not start: {line or self.stderr_text}")
        self.url, self.host, self.port = match.group(1), match.group(2), int(match.group(3))

    def status(self, timeout_s: float = 0.5) -> P.Reply:
        """Query the helicopter (no command, no watchdog reload)."""
        board = VirtualBoard(self.host, self.port, timeout_s=timeout_s)
        board.connect()
        try:
            return board.status()
        finally:
            board.disconnect()

    def kill(self) -> None:
        """SIGKILL the helicopter (a crash)."""
        self.proc.kill()
        self.proc.wait()

    def stop(self) -> None:
        """SIGTERM and wait; what it wrote on stderr is then in :attr:`stderr_text`."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5.0)
            except subprocess.TimeoutExpired:
                self.kill()
        if not self.proc.stderr.closed:
            self.stderr_text = self.proc.stderr.read()
        for stream in (self.proc.stdout, self.proc.stderr):
            stream.close()

    def __enter__(self) -> VirtualHeliProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

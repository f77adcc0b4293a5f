"""The live dashboard's process: a web page of a running ``heli2dof hil``, with STOP.

Started by :class:`heli2dof.explore.live.Dashboard` as
``python -m heli2dof.explore.dashboard STATUS_FILE OUT_DIR HOST PORT``, the token on
its standard input. It reads what the runner publishes (:class:`~.live.LiveStatus`)
and serves

- ``/``: the page (``static/live.html``), which polls ``/api/live`` every
  :data:`POLL_MS` ms;
- ``/api/live?since=K``: the samples from ``K`` on (at most the last
  :data:`WINDOW_S` seconds of them, at most :data:`PLOT_HZ` per second), the timing
  statistics so far (:meth:`~heli2dof.boards.runner.LoopTiming.summary`, as in
  ``timing.json``, at most :data:`TIMING_S` old), and, once the run is over,
  ``timing.json`` itself;
- ``/api/stop`` (POST): the STOP request; the runner sets 0 V at its next sample.

Every request needs the token (:mod:`heli2dof.explore.server`). The process drops any
real-time priority it inherited, is niced, and exits when its standard input closes.
"""

from __future__ import annotations

import json
import math
import os
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import JSONResponse, Response
from starlette.routing import Route

from heli2dof.boards.session import LoopTiming
from heli2dof.engine.result import CSV_COLUMNS
from heli2dof.explore.live import END, PERIOD, ROW, START, LiveStatus
from heli2dof.explore.server import (
    Server,
    ServerError,
    listen,
    make_app,
    page,
    url_of,
)

POLL_MS = 25
"""The page asks for new samples this often (ms, from the start of one request to the
next): 40 updates a second where the machine keeps up."""

TIMING_S = 0.25
"""The timing statistics on the page are at most this old (s)."""

WINDOW_S = 20.0
"""The page shows the last this many seconds (s)."""

PLOT_HZ = 100.0
"""The page plots at most this many samples per second of the run (every k-th sample;
the timing statistics use all of them)."""

SENT = ("t_s", "pitch_rad", "pitch_ref_rad", "yaw_rad", "yaw_ref_rad", "v_pitch_V", "v_yaw_V")
"""Log columns sent to the page (angles are sent in degrees)."""

_COLUMNS = [ROW + CSV_COLUMNS.index(name) for name in SENT]
_DEGREES = np.array([name.endswith("_rad") for name in SENT])


def _finite(value: Any) -> Any:
    return None if isinstance(value, float) and not math.isfinite(value) else value


class TimingCache:
    """The timing statistics of the samples so far, recomputed at most every
    :data:`TIMING_S` (a summary of 30 000 samples takes some 2.5 ms)."""

    def __init__(self) -> None:
        self.at, self.summary = -math.inf, None

    def get(self, status: LiveStatus, count: int, final: bool) -> dict[str, Any]:
        """The summary of the first ``count`` samples (fresh when ``final``)."""
        now = time.monotonic()
        if final or self.summary is None or now - self.at >= TIMING_S:
            s, ts = status.samples, float(status.header[PERIOD])
            timing = LoopTiming.of(ts, s[:count, START], s[:count, END]).summary()
            self.at, self.summary = now, {k: _finite(v) for k, v in timing.items()}
        return self.summary


def live_body(
    status: LiveStatus, out_dir: Path, since: int, timing: TimingCache | None = None
) -> dict[str, Any]:
    """The answer of ``/api/live?since=K``."""
    done = status.done  # read before the count: every row of a finished run is then in
    count = status.count
    ts = float(status.header[PERIOD])
    first = min(max(since, count - math.ceil(WINDOW_S / ts)), count)
    stride = max(1, round(1.0 / (PLOT_HZ * ts)))
    first += -first % stride  # every stride-th sample of the run: k = 0, stride, ...
    rows = status.samples[first:count:stride, _COLUMNS].copy()
    rows[:, _DEGREES] = np.degrees(rows[:, _DEGREES])
    body: dict[str, Any] = {
        "first": first,
        "stride": stride,
        "count": count,
        "columns": list(SENT),
        "rows": rows.tolist(),
        "timing": (timing or TimingCache()).get(status, count, final=done),
        "done": done,
        "sample_time_s": ts,
        "samples_planned": int(status.samples.shape[0]),
        "poll_ms": POLL_MS,
    }
    if done:
        path = out_dir / "timing.json"
        body["result"] = json.loads(path.read_text(encoding="utf-8")) if path.exists() else None
    return body


def create_app(status: LiveStatus, out_dir: Path, token: str, host: str) -> Starlette:
    """The dashboard's Starlette app."""

    timing = TimingCache()

    async def live(request: Request) -> Response:
        try:
            since = max(0, int(request.query_params.get("since", "0")))
        except ValueError:
            return JSONResponse({"error": "since must be a whole number"}, status_code=400)
        return JSONResponse(live_body(status, out_dir, since, timing))

    async def stop(request: Request) -> Response:
        status.request_stop()
        return JSONResponse({"stop": "requested"})

    routes = [
        Route("/", page("live.html")),
        Route("/api/live", live),
        Route("/api/stop", stop, methods=["POST"]),
    ]
    return make_app(routes, token, host)


def _lower_priority() -> None:
    """Ordinary scheduling (a real-time parent's policy is inherited), niced."""
    if hasattr(os, "sched_setscheduler"):
        try:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass
    os.nice(10)


def main(argv: list[str]) -> int:
    """Serve the dashboard (see the module docstring); returns the exit code."""
    status_file, out_dir, host, port = argv
    token = sys.stdin.readline().strip()
    _lower_priority()
    try:
        sock = listen(host, int(port))
    except ServerError as exc:
        print(f"error: {exc}", flush=True)
        return 2
    status = LiveStatus.attach(status_file)
    server = Server(create_app(status, Path(out_dir), token, host), sock)

    def exit_with_parent() -> None:
        sys.stdin.read()  # returns when the runner closes our standard input
        server.stop_soon()

    threading.Thread(target=exit_with_parent, daemon=True).start()
    print(f"dashboard: {url_of(sock, token)}", flush=True)
    server.run()
    status.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

"""Subcommands ``heli2dof virtual-heli`` and ``heli2dof hil`` (listed in :mod:`heli2dof.cli`)."""

from __future__ import annotations

import argparse
import math
import signal
import sys
from pathlib import Path

from heli2dof.explore.cli import add_dashboard_arguments


def _positive(flag: str, value: float) -> float:
    from heli2dof.cli import UsageError

    if not (math.isfinite(value) and value > 0):
        raise UsageError(f"{flag} must be a positive number (got {value:g})")
    return value


def _rt_priority(priority: int) -> None:
    from heli2dof.boards.base import set_realtime_priority
    from heli2dof.cli import UsageError

    if priority == 0:
        return
    if not 1 <= priority <= 99:
        raise UsageError(f"--rt-priority must be 0 (off) or 1-99 (got {priority})")
    try:
        set_realtime_priority(priority)
    except PermissionError:
        raise UsageError(
            f"--rt-priority {priority}: not permitted (needs root or CAP_SYS_NICE)"
        ) from None


def _add_rt_priority(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--rt-priority",
        type=int,
        default=0,
        metavar="N",
        help="run under the SCHED_FIFO real-time policy at priority N, 1-99 (0: off; Linux)",
    )


def _scenario(path: str | None):
    from heli2dof.scenario import Scenario, load_scenario

    return load_scenario(path) if path else Scenario()


def _cmd_virtual_heli(args: argparse.Namespace) -> int:
    from heli2dof.boards.virtual import LinkModel, VirtualHelicopter
    from heli2dof.cli import UsageError

    scenario = _scenario(args.scenario)
    for flag in ("latency_ms", "jitter_ms"):
        value = getattr(args, flag)
        if not (math.isfinite(value) and value >= 0):
            raise UsageError(f"--{flag.replace('_', '-')} must not be negative (got {value:g})")
    if not 0 <= args.loss < 1:
        raise UsageError(f"--loss must be in [0, 1) (got {args.loss:g})")
    if args.seed < 0:
        raise UsageError(f"--seed must not be negative (got {args.seed})")
    if not 0 <= args.port <= 65535:
        raise UsageError(f"--port must be 0-65535 (got {args.port})")
    watchdog_s = _positive("--watchdog-ms", args.watchdog_ms) / 1e3
    link = LinkModel(args.latency_ms / 1e3, args.jitter_ms / 1e3, args.loss, args.seed)
    _rt_priority(args.rt_priority)
    try:
        heli = VirtualHelicopter(scenario, args.host, args.port, link, watchdog_s)
    except OSError as exc:
        raise UsageError(
            f"--port {args.port}: cannot listen on {args.host} ({exc.strerror})"
        ) from None
    signal.signal(signal.SIGTERM, lambda *_: heli.stop())
    signal.signal(signal.SIGINT, lambda *_: heli.stop())
    try:
        heli.serve(
            ready=lambda h: print(
                f"virtual helicopter ({scenario.name}) listening: --board virtual://{h.host}:{h.port}",
                flush=True,
            )
        )
    finally:
        heli.close()
    return 0


def _cmd_hil(args: argparse.Namespace) -> int:
    from heli2dof.boards import BoardURLError, board_from_url
    from heli2dof.boards.base import BoardError, BoardUnavailable
    from heli2dof.boards.runner import Limits, RealtimeRun, status_stream
    from heli2dof.cli import UsageError
    from heli2dof.explore.live import start_dashboard

    scenario = _scenario(args.scenario)
    ts = scenario.sample_time_s
    if args.duration is not None:
        if _positive("--duration", args.duration) < ts:
            raise UsageError(f"--duration must be at least sample_time_s = {ts:g} s")
        scenario = scenario.replace(duration_s=args.duration)
    limits = Limits(
        pitch_deg=_positive("--pitch-limit-deg", args.pitch_limit_deg),
        rate_deg_s=_positive("--rate-limit-deg-s", args.rate_limit_deg_s),
    )
    if limits.pitch_deg <= abs(scenario.initial.pitch_deg):
        raise UsageError(
            f"--pitch-limit-deg {limits.pitch_deg:g} does not contain the initial pitch "
            f"{scenario.initial.pitch_deg:g} deg"
        )
    timeout_s = _positive("--timeout-ms", args.timeout_ms) / 1e3
    if timeout_s <= ts:
        raise UsageError(f"--timeout-ms must exceed sample_time_s = {ts * 1e3:g} ms")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} exists and is not a folder")
    for name in ("trajectory.csv", "timing.json"):
        if (out / name).is_dir():
            raise UsageError(f"--out {out}: {name} is already there as a folder")
    try:
        board = board_from_url(args.board, timeout_s)
    except BoardURLError as exc:
        raise UsageError(str(exc)) from None
    run = RealtimeRun(scenario, limits)
    dashboard = start_dashboard(args, scenario, out) if args.dashboard else None
    _rt_priority(args.rt_priority)
    try:
        board.open(ts)
    except BoardUnavailable as exc:
        raise UsageError(str(exc)) from None
    except BoardError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        board.close()
        raise UsageError(f"--out {out}: cannot write there ({exc.strerror})") from None
    outcome = run.run(board, out, status_stream(), dashboard and dashboard.status)
    if dashboard is not None:
        dashboard.close()
    t = outcome.timing
    if outcome.stop_reason is not None:
        print(f"stopped: {outcome.stop_reason}; 0 V sent; log in {out}", file=sys.stderr)
        return outcome.exit_code
    print(
        f"{scenario.name}: {t['samples']} samples at {1 / ts:g} Hz, "
        f"{t['deadlines_missed']} deadlines missed, jitter p99 {t['jitter_p99_s'] * 1e3:.3f} ms "
        f"-> {out}"
    )
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``virtual-heli`` and ``hil`` to the ``heli2dof`` command."""
    vh = subparsers.add_parser(
        "virtual-heli",
        help="serve a simulated helicopter in real time over UDP",
        description="Run the nonlinear plant against the wall clock and answer the UDP "
        "protocol of docs/realtime.md: encoder counts as the rig's encoders give them, "
        "amplifier limits, the scenario's parameter changes and disturbances, optional "
        "seeded latency, jitter and loss, and a watchdog that sets 0 V when commands stop. "
        "Prints its board URL when ready; stops on Ctrl-C or SIGTERM.",
    )
    vh.add_argument("--host", default="127.0.0.1", help="address to listen on (127.0.0.1)")
    vh.add_argument(
        "--port", type=int, default=5005, help="UDP port (5005; 0 picks a free one and prints it)"
    )
    vh.add_argument("--scenario", metavar="FILE", help="scenario file or shipped name (defaults)")
    vh.add_argument("--latency-ms", type=float, default=0.0, help="delay of every command (0)")
    vh.add_argument(
        "--jitter-ms", type=float, default=0.0, help="extra delay, uniform on [0, X) (0)"
    )
    vh.add_argument("--loss", type=float, default=0.0, help="probability a command is lost (0)")
    vh.add_argument("--seed", type=int, default=0, help="seed of latency jitter and loss (0)")
    vh.add_argument(
        "--watchdog-ms", type=float, default=100.0, help="0 V after this long without a command"
    )
    _add_rt_priority(vh)
    vh.set_defaults(handler=_cmd_virtual_heli)

    hil = subparsers.add_parser(
        "hil",
        help="run a scenario's controller in real time against a board",
        description="Run the scenario's controller at its sample time against a board "
        "(virtual://HOST:PORT from 'heli2dof virtual-heli', or quanser://q2_usb/0, "
        "quanser://q8_usb/0), writing DIR/trajectory.csv as it goes and DIR/timing.json at "
        "the end. Any interlock (limits, non-finite values, a silent board, a controller "
        "error, Ctrl-C, SIGTERM) sets 0 V and stops with one line and a non-zero exit code.",
    )
    hil.add_argument("scenario", metavar="SCENARIO", help="a scenario .toml file or shipped name")
    hil.add_argument("--board", required=True, metavar="URL", help="the board (see above)")
    hil.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    hil.add_argument(
        "--duration", type=float, metavar="S", help="run this long (s) instead of duration_s"
    )
    hil.add_argument(
        "--pitch-limit-deg", type=float, default=60.0, help="stop beyond this |pitch| (60)"
    )
    hil.add_argument(
        "--rate-limit-deg-s", type=float, default=500.0, help="stop beyond this |rate| (500)"
    )
    hil.add_argument(
        "--timeout-ms",
        type=float,
        default=100.0,
        help="stop when the board is silent this long; a Quanser card's watchdog time (100)",
    )
    _add_rt_priority(hil)
    add_dashboard_arguments(hil)
    hil.set_defaults(handler=_cmd_hil)

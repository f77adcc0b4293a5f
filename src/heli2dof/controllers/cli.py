"""Subcommand ``heli2dof controllers``: every controller a scenario can name."""

from __future__ import annotations

import argparse

BUILTIN = {
    "lqr": ("Quanser's feed-forward + LQR + integral (either axis)", "[controller.lqr] q, r"),
    "ibs": (
        "integral backstepping, paper eqs. (7)-(16) (either axis)",
        "[controller.backstepping] c1, c2, lambda (and .yaw)",
    ),
    "aibs": (
        "adaptive integral backstepping, eqs. (17)-(21) (pitch)",
        "[controller.backstepping], [controller.adaptation] gamma, mass_min_kg, mass_max_kg, law",
    ),
    "open_loop": ("constant voltages (either axis)", "[controller.open_loop] v_pitch_V, v_yaw_V"),
}
"""The built-in per-axis laws (``pitch = ...``, ``yaw = ...``) and their tables."""


def _cmd_controllers(args: argparse.Namespace) -> int:
    from heli2dof.controllers.registry import ENTRY_POINT_GROUP, describe, registered_names, resolve
    from heli2dof.scenario import ScenarioError

    print("built-in laws ([controller] pitch = NAME, yaw = NAME):")
    for name, (line, options) in BUILTIN.items():
        print(f"  {name:<12} {line}\n  {'':<12} options: {options}")
    names = registered_names()
    print(f"controller classes ([controller] class = NAME; entry points '{ENTRY_POINT_GROUP}'):")
    if not names:
        print("  (none registered; any 'file.py:Name' or 'package.module:Name' works too)")
    for name in names:
        try:
            line, options = describe(resolve(name))
        except ScenarioError as exc:
            line, options = f"cannot be loaded: {exc}", ""
        print(f"  {name:<12} {line}\n  {'':<12} options: {options or '(none)'}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``heli2dof controllers``."""
    p = subparsers.add_parser(
        "controllers",
        help="list the available controllers",
        description="List the built-in laws and every registered controller class, each "
        "with a one-line description and its options.",
    )
    p.set_defaults(handler=_cmd_controllers)

"""Helpers for testing the baselines: a reset context, and a closed loop on the engine."""

from __future__ import annotations

from typing import Any

from heli2dof import parse_scenario
from heli2dof.controllers.interface import ControllerContext
from heli2dof.engine.loop import ClosedLoop
from heli2dof.params import PlantParams


def context(plant: PlantParams, ts: float, **options: Any) -> ControllerContext:
    """The context a controller believing ``plant`` gets at sample time ``ts``."""
    return ControllerContext(ts, plant, plant.v_pitch_max_V, plant.v_yaw_max_V, options)


def closed_loop(name: str, **scenario: Any) -> tuple[Any, Any]:
    """Run the registered controller ``name`` in a scenario (its TOML tables as keywords).

    Returns the result and the controller object after the run.
    """
    loop = ClosedLoop(parse_scenario({**scenario, "controller": {"class": name,
                                      **scenario.get("controller", {})}}))  # fmt: skip
    loop.run()
    return loop.result(), loop.controller


def sine(amplitude_deg: float = 10.0, period_s: float = 20.0) -> dict[str, Any]:
    """A ``[reference.pitch]`` sine table."""
    return {"shape": "sine", "amplitude_deg": amplitude_deg, "period_s": period_s}

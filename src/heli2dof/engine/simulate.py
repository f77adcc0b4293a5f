"""From a :class:`~heli2dof.scenario.Scenario` to the kernel's arrays and back to a result."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import NamedTuple

import numpy as np

from heli2dof.controllers.pair import ControllerPair
from heli2dof.engine.kernel import run_closed_loop
from heli2dof.engine.result import SimulationResult
from heli2dof.model.point_mass import add_point_mass
from heli2dof.references import reference_samples
from heli2dof.scenario import Scenario
from heli2dof.sensors import sensor_arrays

_INDEX_TOL = 1e-6
"""A time within this many RK4 steps below a step's start counts as that step."""


def step_index(t_s: float, step_s: float) -> int:
    """Index of the first RK4 step that starts at or after ``t_s`` (s)."""
    return max(0, math.ceil(t_s / step_s - _INDEX_TOL))


def parameter_schedule(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """True parameter vectors and the RK4 step index from which each applies.

    Changes accumulate in time order: each starts from the parameters in force
    before it, sets the listed values, then adds its point mass.
    """
    current = scenario.plant
    rows, starts = [current.to_array()], [0]
    for change in scenario.changes:
        current = current.replace(**change.values)
        if change.added_mass_kg:
            current = add_point_mass(current, change.added_mass_kg, change.added_mass_arm_m)
        rows.append(current.to_array())
        starts.append(step_index(change.t_s, scenario.step_s))
    return np.array(rows), np.array(starts, dtype=np.int64)


class KernelInputs(NamedTuple):
    """Arguments of :func:`heli2dof.engine.kernel.run_closed_loop` before the outputs."""

    x0: np.ndarray
    substeps: int
    h: float
    param_rows: np.ndarray
    param_start: np.ndarray
    dist_start: np.ndarray
    dist_end: np.ndarray
    dist_torque: np.ndarray
    refs: np.ndarray
    laws: np.ndarray
    cfg: np.ndarray
    gain: np.ndarray
    model: np.ndarray
    cstate: np.ndarray
    sensor_cfg: np.ndarray
    sensor_state: np.ndarray
    noise: np.ndarray


def kernel_inputs(scenario: Scenario) -> KernelInputs:
    """Build fresh kernel arrays for one run of ``scenario``."""
    n, ts, h = scenario.n_samples, scenario.sample_time_s, scenario.step_s
    x0 = scenario.initial.to_state()
    rows, starts = parameter_schedule(scenario)
    dist = scenario.disturbances
    refs = np.stack(
        [
            reference_samples(scenario.reference_pitch, n, ts),
            reference_samples(scenario.reference_yaw, n, ts),
        ],
        axis=1,
    )
    ctrl = ControllerPair(scenario.controller, scenario.plant, ts)
    s_cfg, s_state, noise = sensor_arrays(scenario.sensor, x0, ts, n)
    return KernelInputs(
        x0=x0,
        substeps=scenario.substeps,
        h=h,
        param_rows=rows,
        param_start=starts,
        dist_start=np.array([step_index(d.t_s, h) for d in dist], dtype=np.int64),
        dist_end=np.array([step_index(d.t_s + d.duration_s, h) for d in dist], dtype=np.int64),
        dist_torque=np.array([[d.pitch_torque_Nm, d.yaw_torque_Nm] for d in dist]).reshape(-1, 2),
        refs=np.ascontiguousarray(refs),
        laws=ctrl.laws,
        cfg=ctrl.cfg,
        gain=ctrl.gain,
        model=ctrl.model,
        cstate=ctrl.state,
        sensor_cfg=s_cfg,
        sensor_state=s_state,
        noise=noise,
    )


def allocate_outputs(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Output arrays of :func:`~heli2dof.engine.kernel.run_closed_loop` for ``n`` samples."""
    return np.empty((n, 4)), np.empty((n, 2)), np.empty((n, 2)), np.zeros((n, 2), dtype=np.bool_)


def require_scenario(scenario: object, what: str = "simulate") -> Scenario:
    """``scenario`` if it is a :class:`Scenario`, else a TypeError that says how to make one."""
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, Mapping):
        how = "heli2dof.parse_scenario(mapping) makes one from a TOML-shaped mapping"
    elif isinstance(scenario, str | Path):
        how = "heli2dof.load_scenario(path_or_name) reads one from a file or a shipped name"
    else:
        how = "make one with heli2dof.load_scenario(path_or_name) or heli2dof.parse_scenario"
    raise TypeError(f"{what} takes a heli2dof.Scenario, not {type(scenario).__name__}: {how}")


def simulate(scenario: Scenario) -> SimulationResult:
    """Simulate one scenario.

    Parameters
    ----------
    scenario : Scenario
        A validated scenario (:func:`heli2dof.load_scenario` from a file or a
        shipped name, :func:`heli2dof.parse_scenario` from a mapping, or
        ``heli2dof.Scenario(...)``).

    Returns
    -------
    SimulationResult
        The immutable record of the run, with its metrics.

    Raises
    ------
    TypeError
        For anything but a :class:`~heli2dof.scenario.Scenario` (a dict, a name
        or a path), saying which function makes one.
    """
    scenario = require_scenario(scenario)
    inputs = kernel_inputs(scenario)
    outputs = allocate_outputs(scenario.n_samples)
    n_rows, div_step = run_closed_loop(*inputs, *outputs)
    return SimulationResult.from_kernel(scenario, inputs.refs, outputs, n_rows, div_step)

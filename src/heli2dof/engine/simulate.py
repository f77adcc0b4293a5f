"""From a :class:`~heli2dof.scenario.Scenario` to the kernel's arrays and back to a result."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from heli2dof.controllers.pair import ControllerPair
from heli2dof.engine.result import SimulationResult
from heli2dof.model.point_mass import add_point_mass
from heli2dof.references import run_references
from heli2dof.scenario import ControllerSpec, Scenario
from heli2dof.sensors import sensor_arrays

PLACEHOLDER = ControllerSpec(pitch="open_loop", yaw="open_loop")
"""The built-in arrays of a scenario whose controller is a class (never run)."""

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


class PlantInputs(NamedTuple):
    """What the kernel needs besides the controller: plant, disturbances, references, sensor."""

    x0: np.ndarray
    substeps: int
    h: float
    param_rows: np.ndarray
    param_start: np.ndarray
    dist_start: np.ndarray
    dist_end: np.ndarray
    dist_torque: np.ndarray
    refs: np.ndarray
    sensor_cfg: np.ndarray
    sensor_state: np.ndarray
    noise: np.ndarray


def plant_inputs(scenario: Scenario, n_samples: int | None = None) -> PlantInputs:
    """Fresh plant, disturbance, reference and sensor arrays of ``scenario``.

    ``n_samples`` (default ``scenario.n_samples``) sets how many samples of the
    references and the sensor noise are made; the first ``N`` of them do not depend
    on it (a longer run's samples extend a shorter one's).
    """
    n = scenario.n_samples if n_samples is None else n_samples
    ts, h = scenario.sample_time_s, scenario.step_s
    x0 = scenario.initial.to_state()
    rows, starts = parameter_schedule(scenario)
    dist = scenario.disturbances
    refs = run_references(scenario.reference_pitch, scenario.reference_yaw, n, ts)
    s_cfg, s_state, noise = sensor_arrays(scenario.sensor, x0, ts, n)
    return PlantInputs(
        x0=x0,
        substeps=scenario.substeps,
        h=h,
        param_rows=rows,
        param_start=starts,
        dist_start=np.array([step_index(d.t_s, h) for d in dist], dtype=np.int64),
        dist_end=np.array([step_index(d.t_s + d.duration_s, h) for d in dist], dtype=np.int64),
        dist_torque=np.array([[d.pitch_torque_Nm, d.yaw_torque_Nm] for d in dist]).reshape(-1, 2),
        refs=refs,
        sensor_cfg=s_cfg,
        sensor_state=s_state,
        noise=noise,
    )


class KernelInputs(NamedTuple):
    """Arguments of :func:`heli2dof.engine.kernel.run_samples` after ``k0, k1`` and before
    the outputs (``x0`` is the state at sample 0, not changed by a run)."""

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
    plant = plant_inputs(scenario)
    # a controller class runs outside the compiled laws: their arrays are then a
    # placeholder (open loop) that no sample reads
    spec = PLACEHOLDER if scenario.controller.is_class else scenario.controller
    ctrl = ControllerPair(spec, scenario.plant, scenario.sample_time_s)
    return KernelInputs(
        **plant._asdict(),
        laws=ctrl.laws,
        cfg=ctrl.cfg,
        gain=ctrl.gain,
        model=ctrl.model,
        cstate=ctrl.state,
    )


def allocate_outputs(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Output arrays of :func:`~heli2dof.engine.kernel.run_samples` for ``n`` samples."""
    return np.empty((n, 4)), np.empty((n, 2)), np.empty((n, 2)), np.zeros((n, 2), dtype=np.bool_)


def simulate(scenario: Scenario) -> SimulationResult:
    """Simulate one scenario.

    Parameters
    ----------
    scenario : Scenario
        A validated scenario (:func:`heli2dof.load_scenario`).

    Returns
    -------
    SimulationResult
        The immutable record of the run, with its metrics.

    Raises
    ------
    ControllerError
        When a controller class cannot be built or fails at a sample.
    """
    from heli2dof.engine.loop import ClosedLoop  # the loop builds on this module

    loop = ClosedLoop(scenario)
    loop.run()
    return loop.result()

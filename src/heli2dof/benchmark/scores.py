r"""The benchmark's scores: per run, per test (and sweep), per controller.

Per run (over the samples with ``t >= score_from_s``; :func:`run_row`): for each axis
the RMS, IAE and maximum tracking error, the settling time (from the test's
``settle_from_s`` until the error stays within 1 deg), the control energy
``sum V^2 Ts`` and the share of samples whose voltage was clipped. A run *fails*
when it diverges, its controller raises, or its pitch (yaw) RMS error exceeds the
test's ``failure_pitch_rms_deg`` (``failure_yaw_rms_deg``). Its score is

.. math:: \text{score} = \frac{1}{1 + \mathrm{RMS}_\theta / s_\theta + \mathrm{RMS}_\psi / s_\psi}

(0 for a failed run), with the scales ``pitch_scale_deg`` and ``yaw_scale_deg``.

Per test (:func:`test_table`): a single run's metrics and score; a sweep's *success
rate* (the share of its runs that do not fail) and its *breaking point* (the
smallest perturbation at which a run fails, NaN if none does; relative sweeps order
their sizes by magnitude); a Monte Carlo's success rate.

Per controller (:func:`leaderboard`): the *robustness score*, the mean success rate
over the battery's robustness entries (an ``each`` sweep counts once, with the mean
of its sweeps); the *performance score*, the mean run score over the performance
tests; the *overall score*, their mean; and the ranks by each (1 is best, ties share
the better rank).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from heli2dof.metrics import AXES, window_metrics

METRICS = (
    "rms_error_deg",
    "iae_deg_s",
    "max_error_deg",
    "settling_s",
    "energy_V2s",
    "saturated_fraction",
)
"""Per-axis metrics of a run (columns ``pitch_<name>`` and ``yaw_<name>``)."""

METRIC_COLUMNS = tuple(f"{axis}_{name}" for axis in AXES for name in METRICS)


def run_score(
    pitch_rms_deg: float,
    yaw_rms_deg: float,
    failed: bool,
    pitch_scale_deg: float,
    yaw_scale_deg: float,
) -> float:
    """``1 / (1 + pitch RMS / pitch scale + yaw RMS / yaw scale)``, 0 for a failed run."""
    if failed:
        return 0.0
    return 1.0 / (1.0 + pitch_rms_deg / pitch_scale_deg + yaw_rms_deg / yaw_scale_deg)


def run_row(result: Any, settings: Mapping[str, float]) -> dict[str, Any]:
    """The metrics, failure and score of one run (see the module).

    Parameters
    ----------
    result : SimulationResult
        The run.
    settings : mapping
        ``score_from_s``, ``settle_from_s``, ``failure_pitch_rms_deg``,
        ``failure_yaw_rms_deg``, ``pitch_scale_deg``, ``yaw_scale_deg``.
    """
    end = result.scenario.duration_s + result.scenario.sample_time_s
    scored = window_metrics(result, settings["score_from_s"], end)
    settled = window_metrics(result, settings["settle_from_s"], end, settling=True)
    row: dict[str, Any] = {}
    for axis in AXES:
        for name in METRICS:
            source = settled if name == "settling_s" else scored
            row[f"{axis}_{name}"] = float(source[axis][name])
    pitch, yaw = row["pitch_rms_error_deg"], row["yaw_rms_error_deg"]
    failed = bool(
        result.diverged
        or not (pitch <= settings["failure_pitch_rms_deg"])  # NaN (no scored sample) fails
        or not (yaw <= settings["failure_yaw_rms_deg"])
    )
    row["diverged"] = bool(result.diverged)
    row["failed"] = failed
    row["score"] = run_score(
        pitch, yaw, failed, settings["pitch_scale_deg"], settings["yaw_scale_deg"]
    )
    return row


def failed_row(error: str) -> dict[str, Any]:
    """The row of a run whose controller raised: failed, metrics NaN, ``error`` kept."""
    row: dict[str, Any] = dict.fromkeys(METRIC_COLUMNS, float("nan"))
    row.update(diverged=False, failed=True, score=0.0, error=error)
    return row


def breaking_point(sizes: Sequence[float], failed: Sequence[bool], relative: bool) -> float:
    """The smallest perturbation at which a run fails (NaN if none does).

    Sizes are taken in their order of severity: by magnitude for a ``relative`` sweep
    (the negative side first on a tie), as listed otherwise.
    """
    order = range(len(sizes))
    if relative:
        order = sorted(order, key=lambda i: (abs(sizes[i]), sizes[i]))
    for i in order:
        if failed[i]:
            return float(sizes[i])
    return float("nan")


def test_table(rows: Sequence[Mapping[str, Any]], tests: Sequence[Any]) -> list[dict[str, Any]]:
    """One row per (controller, test): the test's summary (see the module).

    ``rows`` are the runs (with ``controller``, ``test``, ``size``, ``failed`` and the
    metric columns); ``tests`` the battery's :class:`~heli2dof.benchmark.battery.Test`.
    """
    by_key: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    for row in rows:
        by_key.setdefault((row["controller"], row["test"]), []).append(row)
    controllers = list(dict.fromkeys(row["controller"] for row in rows))
    out = []
    for controller in controllers:
        for test in tests:
            runs = sorted(by_key.get((controller, test.name), []), key=lambda r: r["point"])
            if not runs:
                continue
            failed = [bool(r["failed"]) for r in runs]
            entry: dict[str, Any] = {
                "controller": controller,
                "test": test.name,
                "family": test.family,
                "group": test.group,
                "kind": test.kind,
                "runs": len(runs),
                "success_rate": 1.0 - float(np.mean(failed)),
            }
            entry["breaking_point"] = (
                breaking_point([r["size"] for r in runs], failed, test.relative)
                if test.kind == "sweep"
                else float("nan")
            )
            for column in ("pitch_rms_error_deg", "yaw_rms_error_deg", "score"):
                entry[column] = float(np.mean([r[column] for r in runs]))
            out.append(entry)
    return out


def ranks(values: Sequence[float]) -> list[int]:
    """Rank 1 for the largest value; equal values share the better rank (NaN last)."""
    keyed = [(-v if not math.isnan(v) else math.inf) for v in values]
    return [1 + sum(other < mine for other in keyed) for mine in keyed]


def leaderboard(table: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One row per controller, best overall first (see the module for the scores)."""
    controllers = list(dict.fromkeys(row["controller"] for row in table))
    rows = []
    for controller in controllers:
        mine = [r for r in table if r["controller"] == controller]
        families: dict[str, list[float]] = {}
        for r in mine:
            if r["group"] == "robustness":
                families.setdefault(r["family"], []).append(r["success_rate"])
        robustness = [float(np.mean(v)) for v in families.values()]
        performance = [r["score"] for r in mine if r["group"] == "performance"]
        perf_rms = [r["pitch_rms_error_deg"] for r in mine if r["group"] == "performance"]
        rob = float(np.mean(robustness)) if robustness else float("nan")
        perf = float(np.mean(performance)) if performance else float("nan")
        rows.append(
            {
                "controller": controller,
                "robustness_score": rob,
                "performance_score": perf,
                "overall_score": float(np.nanmean([rob, perf]))
                if robustness or performance
                else float("nan"),
                "performance_tests_failed": sum(
                    r["success_rate"] < 1.0 for r in mine if r["group"] == "performance"
                ),
                "mean_pitch_rms_deg": float(np.mean(perf_rms)) if perf_rms else float("nan"),
            }
        )
    for score, rank in (
        ("overall_score", "rank"),
        ("robustness_score", "rank_robustness"),
        ("performance_score", "rank_performance"),
    ):
        for row, r in zip(rows, ranks([row[score] for row in rows]), strict=True):
            row[rank] = r
    return sorted(rows, key=lambda row: (row["rank"], row["controller"]))

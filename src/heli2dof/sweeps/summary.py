"""``summary.md`` of a sweep: per controller setting, how often it tracks well.

A run *succeeds* when it does not diverge and its pitch RMS tracking error is at
most the sweep's ``success_pitch_rms_deg``. Medians and worst cases are over the
runs that did not diverge (a diverged run's metrics cover only the samples before
it diverged); a setting's worst run is its earliest divergence if any run
diverged, else its run with the largest pitch RMS error.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from heli2dof.sweeps.spec import SweepSpec

PITCH_RMS = "pitch.rms_error_deg"
YAW_RMS = "yaw.rms_error_deg"


def controller_keys(spec: SweepSpec) -> list[str]:
    """The grid keys that set the controller: each combination is one setting."""
    return [key for key, _ in spec.grid if key.startswith("controller.")]


def summary_columns(spec: SweepSpec) -> list[str]:
    """The columns of ``runs.parquet`` the summary and the plots use."""
    fixed = ["seed", "error", "diverged", "diverged_at_s", PITCH_RMS, YAW_RMS]
    return ["run", *spec.varied_keys, *fixed]


def read_table(path: str | Path, spec: SweepSpec) -> pa.Table:
    """The columns of ``runs.parquet`` the summary needs (about 50 bytes a run in memory)."""
    names = set(pq.read_schema(path).names)
    return pq.read_table(path, columns=[c for c in summary_columns(spec) if c in names])


def _codes(column: pa.ChunkedArray) -> tuple[np.ndarray, int]:
    """Each row's value as a small integer (equal values, equal codes), and how many there are."""
    try:
        encoded = pc.dictionary_encode(column.combine_chunks())
    except pa.ArrowNotImplementedError:  # lists (e.g. a grid of LQR weights): by their text
        labels: dict[str, int] = {}
        codes = [labels.setdefault(repr(v), len(labels)) for v in column.to_pylist()]
        return np.array(codes, dtype=np.int64), len(labels)
    return encoded.indices.to_numpy(zero_copy_only=False).astype(np.int64), len(encoded.dictionary)


def settings(table: pa.Table, spec: SweepSpec) -> list[tuple[dict[str, Any], np.ndarray]]:
    """Each controller setting (key -> value) and the row indices of its runs, in run order.

    Settings are listed in the order of their first run.
    """
    keys = controller_keys(spec)
    code = np.zeros(table.num_rows, dtype=np.int64)
    for key in keys:
        codes, n = _codes(table.column(key))
        code = code * n + codes
    _, first, inverse = np.unique(code, return_index=True, return_inverse=True)
    out = []
    for group in np.argsort(first):
        rows = np.flatnonzero(inverse == group)
        out.append(({k: table.column(k)[int(rows[0])].as_py() for k in keys}, rows))
    return out


def diverged_runs(table: pa.Table) -> np.ndarray:
    """Boolean per row: the run diverged (a failed run, with no metrics, did not)."""
    return pc.fill_null(table.column("diverged"), False).to_numpy(zero_copy_only=False)


def failed_runs(table: pa.Table) -> np.ndarray:
    """Boolean per row: the run's controller failed (its ``error`` says why)."""
    if "error" not in table.column_names:
        return np.zeros(table.num_rows, dtype=bool)
    return pc.is_valid(table.column("error")).to_numpy(zero_copy_only=False)


def is_success(table: pa.Table, spec: SweepSpec) -> np.ndarray:
    """Boolean per row: ran, did not diverge and pitch RMS error <= the threshold."""
    rms = table.column(PITCH_RMS).to_numpy(zero_copy_only=False).astype(float)
    return ~diverged_runs(table) & ~failed_runs(table) & (rms <= spec.success_pitch_rms_deg)


def _fmt(value: Any) -> str:
    return f"{value:.6g}" if isinstance(value, float) else str(value)


def _stat(values: np.ndarray, how) -> str:
    return f"{how(values):.3f}" if values.size else "-"


def _worst(table: pa.Table, rows: np.ndarray) -> int:
    failed = failed_runs(table)[rows]
    if failed.any():
        return int(rows[failed][0])
    diverged = diverged_runs(table)[rows]
    if diverged.any():
        at = table.column("diverged_at_s").to_numpy(zero_copy_only=False)[rows]
        return int(rows[diverged][np.argmin(at[diverged])])
    return int(rows[np.argmax(table.column(PITCH_RMS).to_numpy(zero_copy_only=False)[rows])])


def summary_markdown(table: pa.Table, spec: SweepSpec) -> str:
    """The text of ``summary.md``."""
    keys = controller_keys(spec)
    success = is_success(table, spec)
    diverged, failed = diverged_runs(table), failed_runs(table)
    pitch = table.column(PITCH_RMS).to_numpy(zero_copy_only=False).astype(float)
    yaw = table.column(YAW_RMS).to_numpy(zero_copy_only=False).astype(float)
    varied = [f"`{k}` ({len(v)} values)" for k, v in spec.grid]
    varied += [f"`{r.key}` ({r.describe()})" for r in spec.random]
    lines = [
        f"# Sweep of `{spec.base_name}`",
        "",
        f"{spec.n_runs} runs: {spec.samples} per grid point, seed {spec.seed}; varied: "
        f"{', '.join(varied)}. Definition sha256 `{spec.digest[:16]}`.",
        "",
        "A run **succeeds** when it does not diverge and its pitch RMS tracking error is "
        f"at most **{spec.success_pitch_rms_deg:g} deg** (`success_pitch_rms_deg`). Medians "
        "and worst cases (RMS errors in deg) are over the runs that did not diverge; a "
        "*failed* run is one whose controller raised or returned a bad value (its row's "
        "`error` says why).",
        "",
    ]
    header = [*(f"`{k}`" for k in keys), "runs", "success", "diverged", "failed"]
    header += ["pitch RMS median", "pitch RMS worst", "yaw RMS median", "yaw RMS worst"]
    lines += ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    worst_lines = []
    for setting, rows in settings(table, spec):
        ok = rows[~diverged[rows] & ~failed[rows]]
        cells = [_fmt(v) for v in setting.values()]
        cells += [str(rows.size), f"{success[rows].mean():.1%}", str(int(diverged[rows].sum()))]
        cells += [str(int(failed[rows].sum()))]
        cells += [_stat(pitch[ok], np.median), _stat(pitch[ok], np.max)]
        cells += [_stat(yaw[ok], np.median), _stat(yaw[ok], np.max)]
        lines.append("| " + " | ".join(cells) + " |")
        worst = _worst(table, rows)
        row = {name: table.column(name)[worst].as_py() for name in table.column_names}
        label = ", ".join(f"{k} = {_fmt(v)}" for k, v in setting.items()) or "all runs"
        params = ", ".join(f"`{k}` = {_fmt(row[k])}" for k in spec.varied_keys if k not in keys)
        if row.get("error"):
            outcome = f"failed: {row['error']}"
        elif row["diverged"]:
            outcome = f"diverged at {row['diverged_at_s']:.3f} s"
        else:
            outcome = f"pitch RMS {row[PITCH_RMS]:.3f} deg, yaw RMS {row[YAW_RMS]:.3f} deg"
        params = params or "base values"
        worst_lines.append(f"- {label}: run {row['run']} (seed {row['seed']}): {params}; {outcome}")
    lines += ["", "## Worst run of each setting", "", *worst_lines, ""]
    return "\n".join(lines)

"""Sweep figures: each run's pitch and yaw RMS error against each varied key, and the
convergence of a tuning."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from heli2dof.plotting import UNDRAWN_NOTE, drawable, has_undrawn, plt, save_figure
from heli2dof.sweeps.spec import SweepSpec
from heli2dof.sweeps.summary import PITCH_RMS, YAW_RMS, diverged_runs, failed_runs, settings


def _positions(values: list[Any]) -> tuple[np.ndarray, list[str] | None]:
    """Numbers as they are; anything else (laws, flags, lists) as categories 0, 1, ..."""
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return np.asarray(values, dtype=float), None
    labels = list(dict.fromkeys(map(str, values)))
    return np.array([labels.index(str(v)) for v in values], dtype=float), labels


PLOT_RUNS = 50_000
"""Runs drawn at most: of a larger sweep, every k-th run (the title says which)."""


def plot_sweep(table: pa.Table, spec: SweepSpec, folder: str | Path) -> list[Path]:
    """One figure per varied key, ``folder/rms_vs_<key>.png``; returns their paths.

    Runs that diverged are drawn as red crosses along the top of each panel (their
    RMS error covers only the samples before divergence); colours are controller
    settings (:func:`heli2dof.sweeps.summary.settings`). Of more than
    :data:`PLOT_RUNS` runs, every k-th is drawn.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    stride = -(-table.num_rows // PLOT_RUNS)
    shown = f"{spec.n_runs} runs"
    if stride > 1:
        table = table.take(np.arange(0, table.num_rows, stride))
        shown += f", every {stride}th drawn"
    groups = settings(table, spec)
    diverged = diverged_runs(table)
    ran = ~failed_runs(table)  # a failed run has no metrics to draw
    paths = []
    for key in spec.varied_keys:
        raw_x, labels = _positions(table.column(key).to_pylist())
        x = drawable(raw_x)
        undrawn = has_undrawn(raw_x)
        fig, axes = plt.subplots(1, 2, figsize=(10, 4), layout="constrained")
        for ax, metric, title in zip(axes, (PITCH_RMS, YAW_RMS), ("pitch", "yaw"), strict=True):
            raw_y = table.column(metric).to_numpy(zero_copy_only=False).astype(float)
            y = drawable(raw_y)
            undrawn = undrawn or has_undrawn(raw_y)
            for setting, rows in groups:
                ok = rows[~diverged[rows] & ran[rows]]
                name = ", ".join(f"{k.split('.')[-1]}={v}" for k, v in setting.items())
                ax.plot(x[ok], y[ok], ".", alpha=0.6, label=name or None)
            if diverged.any():
                ax.plot(
                    x[diverged],
                    np.full(int(diverged.sum()), 0.98),
                    "x",
                    color="tab:red",
                    transform=ax.get_xaxis_transform(),
                    label="diverged",
                )
            ax.set_xlabel(key)
            ax.set_ylabel(f"{title} RMS error (deg)")
            ax.grid(True, alpha=0.3)
            if labels is not None:
                ax.set_xticks(range(len(labels)), labels)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize="small")
        note = f" ({UNDRAWN_NOTE})" if undrawn else ""
        fig.suptitle(f"{spec.base_name}: {shown}{note}")
        path = folder / f"rms_vs_{key.replace('.', '_')}.png"
        save_figure(fig, path, dpi=100)
        plt.close(fig)
        paths.append(path)
    return paths


def plot_convergence(
    evaluations: Sequence[int],
    best: Sequence[float],
    reference_cost: float,
    path: str | Path,
    cost_name: str,
) -> None:
    """Best cost found against the number of cost evaluations, with the base gains' cost."""
    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    ax.step(evaluations, best, where="post", label="best so far")
    ax.axhline(reference_cost, color="black", linestyle="--", linewidth=1.0, label="base gains")
    ax.set_xlabel("candidate gain sets evaluated")
    ax.set_ylabel(cost_name)
    ax.grid(True, alpha=0.3)
    ax.legend()
    save_figure(fig, path, dpi=100)
    plt.close(fig)

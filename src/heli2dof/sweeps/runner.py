"""Running a sweep into a folder that survives interruption.

A sweep folder holds ``sweep.json`` (the sweep definition's digest, so a rerun
into it must be the same sweep) and ``parts/``: one Parquet file per finished
chunk of runs, each written under a temporary name and moved into place, so a
part file on disk is always complete. A rerun of the same command skips the
runs its parts hold. When every run is done, the parts are joined, sorted by
run, into ``runs.parquet``, which is therefore the same however often the sweep
was interrupted and whichever back end ran it.

Back ends yield :class:`ChunkResult` objects in the order chunks finish: the local
one runs each chunk through :func:`~heli2dof.sweeps.batch.simulate_many` on all
cores; the Dask one (:mod:`heli2dof.sweeps.dask_backend`) sends chunks to a cluster.
"""

from __future__ import annotations

import functools
import json
import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from heli2dof.engine.result import SimulationResult
from heli2dof.outputs import OutputError
from heli2dof.scenario import Scenario
from heli2dof.sweeps import DEFAULT_CHUNK
from heli2dof.sweeps.batch import simulate_many
from heli2dof.sweeps.spec import SweepSpec, flatten_keys

MANIFEST = "sweep.json"
PARTS = "parts"
TRAJECTORIES = "trajectories"
RUNS = "runs.parquet"


@dataclass(frozen=True)
class ChunkResult:
    """The outcome of a chunk of runs.

    Attributes
    ----------
    runs : list of int
        Run indices.
    metrics : list of dict
        Each run's metrics of ``metrics.json``, nested names joined by dots
        (:func:`~heli2dof.sweeps.spec.flatten_keys`).
    trajectories : list of dict or None
        Each run's trajectory columns by name
        (:attr:`~heli2dof.engine.result.SimulationResult.columns`), when asked for
        (``None`` for a failed run).
    errors : list of str or None
        Why each run failed (its controller class raised or returned a bad value), or
        ``None``.
    """

    runs: list[int]
    metrics: list[dict[str, Any]]
    trajectories: list[dict[str, np.ndarray] | None] | None
    errors: list[str | None] = field(default_factory=list)


def run_chunk(
    runs: Sequence[int],
    scenarios: Sequence[Scenario],
    trajectories: bool,
    workers: int | None = None,
) -> ChunkResult:
    """Simulate one chunk (this is what a Dask task runs, with ``workers=1``).

    A run whose controller class fails has its error message in ``errors`` and no
    metrics (``{}``) or trajectory (``None``).
    """
    results = simulate_many(scenarios, workers=workers, keep_errors=True)
    metrics, tables, errors = [], [], []
    for r in results:
        failed = isinstance(r, Exception)
        metrics.append({} if failed else flatten_keys(r.metrics))
        if trajectories:
            tables.append(None if failed else dict(zip(r.columns, r.table().T, strict=True)))
        errors.append(str(r) if failed else None)
    return ChunkResult(
        runs=list(runs),
        metrics=metrics,
        trajectories=tables if trajectories else None,
        errors=errors,
    )


@functools.cache
def metric_columns() -> dict[str, pa.DataType]:
    """The metric columns of a sweep's table and their types (the keys of ``metrics.json``).

    Taken from the metrics of a one-sample result, so that a chunk whose runs all
    failed has the same columns as any other.
    """
    from heli2dof.metrics import run_metrics

    one = SimulationResult(
        scenario=Scenario(), t=np.zeros(1), x=np.zeros((1, 4)), references=np.zeros((1, 2, 3)),
        voltages=np.zeros((1, 2)), clipped=np.zeros((1, 2), bool), mass_hat=np.ones(1),
        mass_true=np.ones(1), diverged=True, diverged_at_s=1.0,
    )  # fmt: skip
    types = {bool: pa.bool_(), int: pa.int64(), float: pa.float64()}
    return {k: types[type(v)] for k, v in flatten_keys(run_metrics(one)).items()}


def chunks(runs: Sequence[int], size: int) -> list[list[int]]:
    """Consecutive pieces of ``runs`` of at most ``size``."""
    return [list(runs[i : i + size]) for i in range(0, len(runs), size)]


def local_backend(
    work: Iterable[tuple[list[int], list[Scenario]]], trajectories: bool, workers: int | None
) -> Iterator[ChunkResult]:
    """Run chunks one after the other, each on all local cores."""
    for runs, scenarios in work:
        yield run_chunk(runs, scenarios, trajectories, workers)


def _column(values: list[Any], type_: pa.DataType | None = None) -> pa.Array:
    """An Arrow column; a column of nothing but nulls is float64 (a metric never set)."""
    array = pa.array(values, type=type_)
    return array.cast(pa.float64()) if pa.types.is_null(array.type) else array


def _write_atomic(path: Path, write: Callable[[Path], None]) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


class SweepFolder:
    """The output folder of one sweep: manifest, part files, trajectories, the joined table.

    Parameters
    ----------
    out : Path
        The folder; created if missing. An existing folder must be empty or hold
        this same sweep (same digest and the same ``trajectories`` setting).
    spec : SweepSpec
        The sweep.
    trajectories : bool
        Whether each run's trajectory is kept (``trajectories/run-NNNNNN.parquet``).

    Raises
    ------
    OutputError
        When the folder cannot be used; nothing is written then.
    """

    def __init__(self, out: Path, spec: SweepSpec, trajectories: bool) -> None:
        self.out, self.spec, self.trajectories = Path(out), spec, trajectories
        manifest = {
            "definition_sha256": spec.digest,
            "runs": spec.n_runs,
            "trajectories": trajectories,
        }
        path = self.out / MANIFEST
        if self.out.exists() and not self.out.is_dir():
            raise OutputError(f"--out {self.out} exists and is not a folder")
        if path.exists():
            try:
                old = json.loads(path.read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise OutputError(f"--out {self.out}: unreadable {MANIFEST} ({exc})") from None
            if old.get("definition_sha256") != spec.digest:
                raise OutputError(
                    f"--out {self.out} holds a different sweep (another sweep file or base "
                    "scenario); use a new folder"
                )
            if old.get("trajectories") != trajectories:
                flag = "with" if old.get("trajectories") else "without"
                raise OutputError(
                    f"--out {self.out} was started {flag} --trajectories; resume it the same way"
                )
        elif self.out.exists() and any(self.out.iterdir()):
            raise OutputError(f"--out {self.out} is not empty and holds no sweep")
        try:
            (self.out / PARTS).mkdir(parents=True, exist_ok=True)
            if trajectories:
                (self.out / TRAJECTORIES).mkdir(exist_ok=True)
            if not path.exists():
                text = json.dumps(manifest, indent=2) + "\n"
                _write_atomic(path, lambda p: p.write_text(text, encoding="utf-8"))
            for stale in (
                *self.out.glob(f"{PARTS}/.*.tmp"),
                *self.out.glob(f"{TRAJECTORIES}/.*.tmp"),
            ):
                stale.unlink()  # left by a killed run
        except OSError as exc:
            raise OutputError(f"--out {self.out}: cannot write there ({exc.strerror})") from None

    def _parts(self) -> list[Path]:
        return sorted((self.out / PARTS).glob("part-*.parquet"))

    def done_runs(self) -> set[int]:
        """Runs whose rows are on disk."""
        done: set[int] = set()
        for part in self._parts():
            done.update(pq.read_table(part, columns=["run"]).column("run").to_pylist())
        return done

    def rows(self, result: ChunkResult) -> pa.Table:
        """A chunk's rows: ``run``, the varied keys, ``seed``, then the metrics."""
        spec = self.spec
        values = [spec.run_values(r) for r in result.runs]
        columns: dict[str, pa.Array] = {"run": pa.array(result.runs, pa.int64())}
        for key, grid_values in spec.grid:
            columns[key] = _column([v[key] for v in values], pa.array(grid_values).type)
        for r in spec.random:
            columns[r.key] = pa.array([v[r.key] for v in values], pa.float64())
        columns["seed"] = pa.array([spec.run_seed(r) for r in result.runs], pa.int64())
        errors = result.errors or [None] * len(result.runs)
        columns["error"] = pa.array(errors, pa.string())
        for name, type_ in metric_columns().items():
            columns[name] = pa.array([m.get(name) for m in result.metrics], type_)
        return pa.table(columns)

    def write(self, result: ChunkResult) -> None:
        """Write a finished chunk: trajectories first, then its part file (the commit)."""
        if result.trajectories is not None:
            for run, columns in zip(result.runs, result.trajectories, strict=True):
                if columns is None:
                    continue  # the run failed: its row says why
                traj = pa.table(columns)
                path = self.out / TRAJECTORIES / f"run-{run:06d}.parquet"
                _write_atomic(path, lambda p, t=traj: pq.write_table(t, p))
        part = self.out / PARTS / f"part-{result.runs[0]:07d}.parquet"
        table = self.rows(result)
        _write_atomic(part, lambda p: pq.write_table(table, p))

    def table(self) -> pa.Table:
        """Every run's row, sorted by run (all runs must be done)."""
        table = pa.concat_tables([pq.read_table(p) for p in self._parts()])
        table = table.sort_by("run").combine_chunks()
        if table.column("run").to_pylist() != list(range(self.spec.n_runs)):
            raise OutputError(f"--out {self.out}: the part files do not hold every run once")
        return table


def write_table(table: pa.Table, path: Path) -> None:
    """Write a Parquet file under a temporary name, then move it into place."""
    _write_atomic(path, lambda p: pq.write_table(table, p))


Backend = Callable[[list[tuple[list[int], list[Scenario]]], bool], Iterator[ChunkResult]]
"""``backend(work, trajectories)``: runs ``(runs, scenarios)`` chunks, yields their results."""


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    *,
    trajectories: bool = False,
    chunk: int = DEFAULT_CHUNK,
    backend: Backend | None = None,
    on_start: Callable[[int, int], None] | None = None,
    on_chunk: Callable[[int], None] | None = None,
) -> pa.Table:
    """Run every run of ``spec`` not yet in ``out`` and return the whole table.

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    out : str or Path
        Its folder (see :class:`SweepFolder`); part files are written as chunks finish.
    trajectories : bool
        Keep each run's trajectory.
    chunk : int
        Runs per chunk.
    backend : callable, optional
        Where chunks run (:data:`Backend`); by default :func:`local_backend` on all cores.
    on_start, on_chunk : callable, optional
        Called with ``(total, already done)`` once, then with each finished chunk's size.

    Returns
    -------
    pyarrow.Table
        One row per run, sorted by run.

    Raises
    ------
    ScenarioError
        For a run whose scenario is invalid, before anything is written.
    OutputError
        For an unusable folder, before any run.
    """
    scenarios = spec.scenarios(range(spec.n_runs))
    folder = SweepFolder(Path(out), spec, trajectories)
    done = folder.done_runs()
    pending = [r for r in range(spec.n_runs) if r not in done]
    if on_start:
        on_start(spec.n_runs, spec.n_runs - len(pending))
    work = [(runs, [scenarios[r] for r in runs]) for runs in chunks(pending, chunk)]
    backend = backend or functools.partial(local_backend, workers=None)
    for result in backend(work, trajectories):
        folder.write(result)
        if on_chunk:
            on_chunk(len(result.runs))
    return folder.table()

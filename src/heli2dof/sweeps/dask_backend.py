"""The Dask back end: chunks of runs as tasks on a ``dask.distributed`` cluster.

Each task is :func:`heli2dof.sweeps.runner.run_chunk` on one chunk with one thread
(a Dask worker runs as many tasks at once as it has threads), so the cluster's
scheduling overhead is paid once per chunk, not per run. Dask is an optional
extra: ``pip install "heli2dof[dask]"``. This module imports it only when used.
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Iterator
from types import ModuleType

from heli2dof.scenario import Scenario
from heli2dof.sweeps.runner import Backend, ChunkResult, Work, run_chunk

INSTALL_HINT = 'pip install "heli2dof[dask]"'

CONNECT_TIMEOUT_S = 30.0
"""How long to wait for a scheduler (s)."""

IN_FLIGHT_PER_THREAD = 2
"""Chunks sent ahead per worker thread: the cluster stays busy, and the client builds
and holds only these chunks' scenarios, however many runs the sweep has."""


class DaskError(RuntimeError):
    """Dask is missing (the message says how to install it) or the cluster is unreachable."""


def require_distributed() -> ModuleType:
    """The ``distributed`` package, or a :class:`DaskError` saying how to install it."""
    try:
        import distributed
    except ImportError:
        raise DaskError(f"Dask is not installed; install it with: {INSTALL_HINT}") from None
    return distributed


def dask_backend(scheduler: str | None = None, local_workers: int | None = None) -> Backend:
    """A back end that sends each chunk as one task to a Dask cluster.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler, e.g. ``tcp://10.0.0.5:8786``.
    local_workers : int, optional
        Otherwise, start a ``LocalCluster`` of this many worker processes, one
        thread each, listening on 127.0.0.1 only; it is closed when the sweep ends.

    Notes
    -----
    The cluster is reached only when the first chunk is sent, so a sweep whose
    runs are all done never starts one.
    """
    distributed = require_distributed()

    def run(work: Work, trajectories: bool) -> Iterator[ChunkResult]:
        work = iter(work)
        first = next(work, None)
        if first is None:
            return
        try:
            if scheduler is not None:
                cluster = None
                client = distributed.Client(scheduler, timeout=CONNECT_TIMEOUT_S)
            else:
                cluster = distributed.LocalCluster(
                    n_workers=local_workers,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                    # our own cluster: a failed task reaches us through its future; the
                    # workers' logs are noise on the command line (e.g. a heartbeat racing
                    # the scheduler's shutdown printed a traceback after a good sweep)
                    silence_logs=logging.CRITICAL,
                )
                client = distributed.Client(cluster)
        except (OSError, TimeoutError) as exc:
            raise DaskError(f"cannot reach the cluster ({exc})") from None
        try:

            def submit(chunk: tuple[list[int], list[Scenario]]):
                runs, scenarios = chunk
                return client.submit(run_chunk, runs, scenarios, trajectories, 1, pure=False)

            threads = sum(client.nthreads().values()) or 1
            futures = distributed.as_completed([submit(first)])
            for chunk in itertools.islice(work, IN_FLIGHT_PER_THREAD * threads - 1):
                futures.add(submit(chunk))
            for future in futures:
                yield future.result()
                future.release()
                chunk = next(work, None)
                if chunk is not None:
                    futures.add(submit(chunk))
        finally:
            client.close()
            if cluster is not None:
                cluster.close()

    return run

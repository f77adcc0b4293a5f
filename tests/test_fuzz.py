"""Fuzz: random scenario, sweep and tune files through the CLI and the public API.

Every case must succeed cleanly or be refused with one line and exit 2 (the rule
is :func:`fuzz_inputs.check`). A fixed seed keeps the suite deterministic and
quick; ``benchmarks/bench_fuzz.py`` runs the same cases longer and counts them.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from fuzz_inputs import cases, check
from hypothesis import HealthCheck, given, settings

FUZZ_SETTINGS = settings(
    max_examples=80,
    derandomize=True,  # a fixed seed: the same cases on every run
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


@FUZZ_SETTINGS
@given(case=cases())
def test_random_files_succeed_or_are_refused_in_one_line(case) -> None:
    with tempfile.TemporaryDirectory(prefix="heli2dof-fuzz-") as folder:
        check(case, Path(folder))

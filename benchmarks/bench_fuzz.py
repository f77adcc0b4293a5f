"""The fuzz of ``tests/test_fuzz.py``, longer: random scenario, sweep and tune files
through the CLI and the public API, with the counts of cases and outcomes.

    .venv/bin/python benchmarks/bench_fuzz.py --examples 2000 --seed 1

Every case must succeed cleanly or be refused with one line and exit 2
(``tests/fuzz_inputs.py`` says exactly what is checked). The first case that breaks
the rule is shrunk by hypothesis and printed, and the script exits 1.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from fuzz_inputs import OUTCOMES, REASONS, cases, check  # noqa: E402
from hypothesis import HealthCheck, given, seed, settings  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--examples", type=int, default=2000, help="cases to try (default 2000)")
    parser.add_argument("--seed", type=int, default=1, help="hypothesis seed (default 1)")
    parser.add_argument("--reasons", type=int, default=12, help="refusal reasons shown")
    args = parser.parse_args()

    @seed(args.seed)
    @settings(
        max_examples=args.examples,
        database=None,
        deadline=None,
        suppress_health_check=list(HealthCheck),
    )
    @given(case=cases())
    def fuzz(case) -> None:
        with tempfile.TemporaryDirectory(prefix="heli2dof-fuzz-") as folder:
            check(case, Path(folder))

    start = time.perf_counter()
    failed = None
    try:
        fuzz()
    except AssertionError as exc:  # hypothesis re-raises the shrunk failure
        failed = exc
    except Exception as exc:  # noqa: BLE001 - an exception is a finding, not a crash
        failed = exc
    elapsed = time.perf_counter() - start
    total = sum(OUTCOMES.values())
    print(f"fuzz: {total} cases checked (shrinking included) in {elapsed:.1f} s, seed {args.seed}")
    for key in sorted(OUTCOMES):
        print(f"  {key:<16} {OUTCOMES[key]}")
    print("most common refusals:")
    for reason, n in REASONS.most_common(args.reasons):
        print(f"  {n:>5}  {reason}")
    if failed is not None:
        print(f"FAILED: {type(failed).__name__}: {failed}")
        return 1
    print("every case succeeded cleanly or was refused in one line with exit 2")
    return 0


if __name__ == "__main__":
    sys.exit(main())

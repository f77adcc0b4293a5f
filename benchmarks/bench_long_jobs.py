"""Memory and first feedback of huge jobs: sweeps of 10^10 runs, and the longest run.

For each huge sweep (10^10 runs of the 60 s ``fig12_aibs_mass``, once as Monte Carlo
``samples`` and once as a grid of 1000 x 1000 values x 10^4 samples), ``heli2dof sweep
--yes`` runs as a child process for ``--seconds`` (60 s by default) while its resident
memory (``VmRSS`` of ``/proc/PID/status``) is read every 0.2 s; then it is stopped with
SIGTERM. Reported: the time to the plan line (count and estimate) and to the first
finished chunk, the runs done, the peak memory, and its growth over the second half
of the run (MB per minute; a sweep that kept each run's scenario grew ~12 MB/s). The
same sweep without ``--yes`` must be refused: its time to the refusal is reported.

Then the memory a run needs per controller sample in a chunk
(``heli2dof.sweeps.runner.BYTES_PER_SAMPLE``): the peak traced by ``tracemalloc``
while :func:`~heli2dof.sweeps.runner.run_chunk` runs 20 runs of 600 s (12 000 samples),
divided by the samples, without and with trajectories; and, with ``--long-run``, the
peak memory and time of ``heli2dof run`` at the longest run allowed
(``MAX_SAMPLES`` = 10^6 samples).

    python benchmarks/bench_long_jobs.py [--seconds 60] [--long-run]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import threading
import time
import tracemalloc
from pathlib import Path

MONTE_CARLO = """\
base = "fig12_aibs_mass"
samples = 10000000000
[random]
"plant.mass_kg" = { uniform = [1.0, 2.5] }
"""

GRID = """\
base = "fig12_aibs_mass"
samples = 10000
[grid]
"plant.mass_kg" = [MASSES]
"controller.adaptation.gamma" = [GAMMAS]
"""


def rss_mb(pid: int) -> float | None:
    """Resident memory of a process (MB), or None once it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None


def heli(*args: str) -> list[str]:
    return [sys.executable, "-m", "heli2dof", *args]


def refusal_s(sweep: Path, out: Path) -> float:
    t0 = time.perf_counter()
    proc = subprocess.run(heli("sweep", str(sweep), "--out", str(out)), capture_output=True)
    elapsed = time.perf_counter() - t0
    assert proc.returncode == 2 and b"--yes" in proc.stderr, proc.stderr
    assert not out.exists()
    return elapsed


def huge_sweep(sweep: Path, out: Path, seconds: float) -> dict:
    """Run a huge sweep for ``seconds``, sampling its memory."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        heli("sweep", str(sweep), "--out", str(out), "--yes", "--no-plots"),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    first_line: dict[str, float | str] = {}

    def read_stderr() -> None:
        line = proc.stderr.readline()
        first_line.update(t=time.perf_counter() - t0, text=line.strip())
        for _ in proc.stderr:
            pass

    reader = threading.Thread(target=read_stderr, daemon=True)
    reader.start()
    samples: list[tuple[float, float]] = []
    first_part = None
    while (t := time.perf_counter() - t0) < seconds:
        mb = rss_mb(proc.pid)
        if mb is None:
            raise RuntimeError(f"the sweep ended early: {first_line}")
        samples.append((t, mb))
        if first_part is None and any((out / "parts").glob("part-*.parquet")):
            first_part = t
        time.sleep(0.2)
    proc.terminate()
    proc.wait(timeout=60)
    reader.join(timeout=5)
    runs = sum(1 for _ in (out / "parts").glob("part-*.parquet")) * 100
    half = [(t, m) for t, m in samples if t >= seconds / 2]
    growth = (half[-1][1] - half[0][1]) / ((half[-1][0] - half[0][0]) / 60)
    return {
        "plan_s": first_line.get("t"),
        "plan": first_line.get("text"),
        "first_chunk_s": first_part,
        "runs": runs,
        "peak_mb": max(m for _, m in samples),
        "growth_mb_min": growth,
        "exit": proc.returncode,
    }


def bytes_per_sample(trajectories: bool) -> float:
    """Peak traced memory of one chunk of 20 runs of 600 s, per sample."""
    from heli2dof import parse_scenario
    from heli2dof.sweeps.runner import run_chunk

    scenarios = [parse_scenario({"duration_s": 600.0, "plant": {"mass_kg": 1.0 + 0.05 * i}})
                 for i in range(20)]  # fmt: skip
    run_chunk(list(range(2)), scenarios[:2], trajectories)  # compile / load first
    tracemalloc.start()
    try:
        run_chunk(list(range(20)), scenarios, trajectories)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return peak / sum(s.n_samples for s in scenarios)


def long_run(folder: Path) -> dict:
    """Peak memory and time of ``heli2dof run`` at the longest run allowed."""
    from heli2dof.scenario import MAX_SAMPLES

    scenario = folder / "long.toml"
    scenario.write_text(f"duration_s = {MAX_SAMPLES * 0.05}\n")
    t0 = time.perf_counter()
    proc = subprocess.Popen(heli("run", str(scenario), "--out", str(folder / "long")),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    peak = 0.0
    while proc.poll() is None:
        peak = max(peak, rss_mb(proc.pid) or 0.0)
        time.sleep(0.1)
    assert proc.returncode == 0
    return {"samples": MAX_SAMPLES, "peak_mb": peak, "seconds": time.perf_counter() - t0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--long-run", action="store_true")
    args = parser.parse_args()
    masses = ", ".join(f"{1.0 + 1.5 * i / 999:.6f}" for i in range(1000))
    gammas = ", ".join(f"{1.0 + 19.0 * i / 999:.6f}" for i in range(1000))
    grid = GRID.replace("MASSES", masses).replace("GAMMAS", gammas)
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        rows = []
        for name, text in (
            ("Monte Carlo, samples = 1e10", MONTE_CARLO),
            ("grid 1000 x 1000 x 1e4 samples", grid),
        ):
            sweep = folder / f"{len(rows)}.toml"
            sweep.write_text(text)
            refused = refusal_s(sweep, folder / f"refused-{len(rows)}")
            result = huge_sweep(sweep, folder / f"out-{len(rows)}", args.seconds)
            rows.append((name, refused, result))
        print(f"Huge sweeps, each run for {args.seconds:g} s then stopped (SIGTERM):\n")
        print("| sweep | refused without --yes | plan line | first chunk | runs done "
              "| peak memory | growth, 2nd half |")  # fmt: skip
        print("| --- | --- | --- | --- | --- | --- | --- |")
        for name, refused, r in rows:
            print(
                f"| {name} | {refused:.2f} s | {r['plan_s']:.2f} s | {r['first_chunk_s']:.2f} s "
                f"| {r['runs']} | {r['peak_mb']:.0f} MB | {r['growth_mb_min']:+.1f} MB/min |"
            )
        for name, _, r in rows:
            print(f"\n{name}: {r['plan']}")
        print("\nMemory per controller sample of a run in a chunk (tracemalloc peak):")
        for traj in (False, True):
            print(f"- trajectories={traj}: {bytes_per_sample(traj):.0f} bytes")
        if args.long_run:
            r = long_run(folder)
            print(f"\nheli2dof run of {r['samples']} samples: peak {r['peak_mb']:.0f} MB, "
                  f"{r['seconds']:.1f} s")  # fmt: skip


if __name__ == "__main__":
    main()

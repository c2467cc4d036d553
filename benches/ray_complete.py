"""Throughput of batch completion: `gascn-cli complete --out-dir` against `gascn.ray` with 1 and
2 actors, on the same files, in one run.

    .venv/bin/python benches/ray_complete.py [--scans 400] [--repeats 3] [--model M] [--json F]

Makes --scans realistic partial scans (procedural objects through the virtual depth camera,
PCD files) in a temporary folder, then times each way of completing all of them into a fresh
output folder, --repeats times, and prints the median clouds/s. The CLI runs as a user runs
it (one process: start, model load, read, complete, write); the Ray jobs run in one local
cluster (`ray.init(num_cpus=2)`, started once and timed apart) through the same functions as
`python -m gascn.ray complete`. Needs the release CLI (`cargo build --release -p gascn-cli`).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import gascn

ROOT = Path(__file__).resolve().parents[1]


def make_scans(d: Path, n: int) -> None:
    cats = gascn.shape_categories()
    k = 0
    seed = 0
    while k < n:
        cat = cats[seed % len(cats)]
        for view in gascn.scan(gascn.procedural_shape(cat, seed=seed), views=4, seed=seed):
            if k == n:
                break
            (d / cat).mkdir(parents=True, exist_ok=True)
            gascn.write_point_cloud(d / cat / f"{k:05d}.pcd", view.points)
            k += 1
        seed += 1


def time_cli(cli: Path, scans: Path, out: Path, args: list[str]) -> float:
    start = time.perf_counter()
    run = subprocess.run(
        [str(cli), "complete", str(scans), "--out-dir", str(out), "--json", *args],
        capture_output=True,
        text=True,
        check=True,
    )
    seconds = time.perf_counter() - start
    assert json.loads(run.stdout)["failed"] == []
    return seconds


def time_ray(scans: Path, out: Path, actors: int, threads: int, batch: int, model: str | None) -> float:
    import gascn.ray as gr

    start = time.perf_counter()
    jobs, root = gr.plan(scans, out)
    ds = gr.complete(
        gr.read_point_clouds([j[0] for j in jobs]),
        model,
        actors=actors,
        threads=threads,
        batch_size=batch,
    )
    summary = gr.write_completions(ds, out, root=root)
    seconds = time.perf_counter() - start
    assert summary.written == len(jobs) and not summary.failed, summary
    return seconds


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scans", type=int, default=400)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--batch", type=int, default=8, help="clouds per forward pass, all runs")
    ap.add_argument("--model", help="checkpoint (default: the bundled model)")
    ap.add_argument("--cli", default=str(ROOT / "target" / "release" / "gascn-cli"))
    ap.add_argument("--json", help="also write the results here")
    a = ap.parse_args()
    cli = Path(a.cli)
    if not cli.is_file():
        sys.exit(f"{cli}: build it first (cargo build --release -p gascn-cli)")
    import ray

    tmp = Path(tempfile.mkdtemp(prefix="gascn-ray-bench-"))
    try:
        scans = tmp / "scans"
        make_scans(scans, a.scans)
        start = time.perf_counter()
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
        startup = time.perf_counter() - start
        extra = ["--model", a.model] if a.model else []
        runs: list[tuple[str, Any]] = [
            ("gascn-cli complete (2 threads)",
             lambda o: time_cli(cli, scans, o, ["--batch", str(a.batch), *extra])),
            ("gascn.ray, 1 actor x 2 threads",
             lambda o: time_ray(scans, o, 1, 2, a.batch, a.model)),
            ("gascn.ray, 2 actors x 1 thread",
             lambda o: time_ray(scans, o, 2, 1, a.batch, a.model)),
        ]  # fmt: skip
        results = []
        for name, fn in runs:
            times = []
            for r in range(a.repeats):
                out = tmp / f"out-{len(results)}-{r}"
                times.append(fn(out))
                shutil.rmtree(out)
            med = statistics.median(times)
            results.append({"run": name, "median_s": med, "clouds_per_s": a.scans / med,
                            "times_s": times})  # fmt: skip
        base = results[0]["clouds_per_s"]
        print(f"{a.scans} scans, model {a.model or 'bundled default'}, batch {a.batch}, "
              f"{os.cpu_count()} CPUs; local Ray start {startup:.1f} s (not counted)")  # fmt: skip
        print(f"{'run':<34} {'median s':>9} {'clouds/s':>9} {'vs CLI':>7}")
        for r in results:
            print(f"{r['run']:<34} {r['median_s']:>9.2f} {r['clouds_per_s']:>9.1f} "
                  f"{r['clouds_per_s'] / base:>6.2f}x")  # fmt: skip
        if a.json:
            Path(a.json).write_text(json.dumps({"scans": a.scans, "ray_start_s": startup,
                                                "results": results}, indent=1))  # fmt: skip
    finally:
        ray.shutdown()
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

#!/usr/bin/env python3
"""gascn's network against its PyTorch-eager twin, in one run (issue 14's benchmark).

For every preset and precision asked for, runs ``examples/bench_model`` (gascn: the trainer's
step and the network's forward through libtorch from Rust) and ``benches/twin.py`` (the same
network written in plain PyTorch, parameter counts checked against gascn's), alternating, on
the same inputs, threads and batch, and prints one Markdown table with the ratios. Run through
``scripts/bench --model``; results also go to ``bench-results/model.json``.

    benches/model_bench.py [--presets cpu,paper,pcn] [--precisions fp32,bf16] [--data DIR]
                           [--steps 10] [--infer-reps 30] [--threads 2] [--baseline EXE]
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def gascn_run(exe: Path, preset: str, precision: str, a: argparse.Namespace) -> dict:
    cmd = [str(exe), "--preset", preset, "--precision", precision, "--batch", str(a.batch),
           "--steps", str(a.steps), "--infer-reps", str(a.infer_reps), "--threads", str(a.threads)]
    if a.data:
        cmd += ["--data", str(a.data)]
    if preset in a.weights:
        cmd += ["--weights", a.weights[preset]]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def twin_run(preset: str, precision: str, a: argparse.Namespace, tmp: Path) -> dict:
    path = tmp / f"twin-{preset}-{precision}.json"
    cmd = [sys.executable, str(ROOT / "benches" / "twin.py"), "--preset", preset,
           "--precision", precision, "--batch", str(a.batch), "--reps", str(a.steps),
           "--infer-reps", str(a.infer_reps), "--threads", str(a.threads), "--json", str(path),
           # The same heap settings as gascn's memory::reuse_freed_memory: like for like.
           "--malloc", "reuse"]
    if a.data:
        cmd += ["--data", str(a.data)]
    if preset in a.weights:
        cmd += ["--weights", a.weights[preset]]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return json.loads(path.read_text())["summary"][0]


def row(g: dict, t: dict, before: dict | None) -> str:
    def ratio(x: float, y: float) -> str:
        return f"{x / y:.2f}×" if y else "—"
    gt, tt = g["train_samples_per_s"], t["train_samples_per_s"]
    g1, t1 = g["infer_1_ms"], t["infer_1_ms"]
    g8, t8 = g["infer_8_clouds_per_s"], t["infer_8_clouds_per_s"]
    train_before = infer_before = ""
    if before:
        b1 = before["infer_1_ms"]
        train_before = f"{before['train_samples_per_s']:.2f} | "
        infer_before = f"{b1['median']:.1f} / {b1['p90']:.1f} | "
    return (f"| {g['preset']} | {g['precision']} | {tt:.2f} | {train_before}{gt:.2f} | "
            f"**{ratio(gt, tt)}** | {t1['median']:.1f} / {t1['p90']:.1f} | {infer_before}"
            f"{g1['median']:.1f} / {g1['p90']:.1f} | **{ratio(t1['median'], g1['median'])}** | "
            f"{t8:.1f} | {g8:.1f} |")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--presets", default="cpu,paper,pcn")
    ap.add_argument("--precisions", default="fp32,bf16")
    ap.add_argument("--data", type=Path, help="a PCN-layout dataset (default: synthetic clouds)")
    ap.add_argument("--weights", action="append", default=[], metavar="PRESET=CKPT",
                    help="start PRESET from these gascn weights on both sides (default for cpu: "
                         "crates/gascn-core/models/gascn-cpu-default.safetensors, the bundled model)")
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--steps", type=int, default=10, help="timed training steps")
    ap.add_argument("--infer-reps", type=int, default=30)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--exe", type=Path, default=ROOT / "target" / "release" / "examples" / "bench_model")
    ap.add_argument("--baseline", type=Path, metavar="EXE",
                    help="an earlier build of examples/bench_model, timed in the same run "
                         "(before/after columns)")
    ap.add_argument("--json", type=Path, default=ROOT / "bench-results" / "model.json")
    a = ap.parse_args()
    a.weights = dict(w.split("=", 1) for w in a.weights)
    trained = ROOT / "crates" / "gascn-core" / "models" / "gascn-cpu-default.safetensors"
    if "cpu" not in a.weights and trained.is_file():
        a.weights["cpu"] = str(trained)
    a.json.parent.mkdir(parents=True, exist_ok=True)
    results = []
    lines = [
        f"batch {a.batch} for training (forward, exact Chamfer-L1 loss, backward, Adam), "
        f"{a.threads} threads; inference = one forward without autograd. Median (p90) of "
        f"{a.steps} steps / {a.infer_reps} calls. Inputs: "
        f"{a.data or 'synthetic spheres'}; weights: "
        f"{', '.join(f'{k} {v}' for k, v in a.weights.items()) or 'initial'} (others initial).",
        "",
    ]
    was = "gascn before | " if a.baseline else ""
    lines += [
        f"| preset | precision | training samples/s, twin | {was}gascn | gascn ÷ twin | one cloud "
        f"ms (median / p90), twin | {was}gascn | twin ÷ gascn | batch-8 clouds/s, twin | gascn |",
        "|---|---|" + "---:|" * (10 if a.baseline else 8),
    ]
    for preset in a.presets.split(","):
        for precision in a.precisions.split(","):
            print(f"model bench: {preset} {precision} ...", file=sys.stderr, flush=True)
            before = gascn_run(a.baseline, preset, precision, a) if a.baseline else None
            g = gascn_run(a.exe, preset, precision, a)
            t = twin_run(preset, precision, a, a.json.parent)
            if g["parameters"] != t["parameters"] or g["fine_points"] != t["fine_points"]:
                raise SystemExit(f"model bench: {preset}: the twin is not the same network "
                                 f"({t['parameters']} vs {g['parameters']} parameters)")
            results.append({"gascn": g, "twin": t} | ({"gascn_before": before} if before else {}))
            lines.append(row(g, t, before))
    a.json.write_text(json.dumps(results, indent=2) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())

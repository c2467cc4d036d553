"""``python -m gascn.ray``: batch completion and evaluation on a Ray cluster.

    python -m gascn.ray complete INPUT OUT_DIR [--address auto] [--actors N] [--batch-size B]
    python -m gascn.ray eval PRED_DIR GT_DIR [--address auto] [--json | --markdown]

``complete`` mirrors ``gascn-cli complete INPUT --out-dir OUT_DIR``: the same inputs (a file,
a folder or a glob), the same output layout and files, outputs that exist skipped (a rerun
resumes), every failure listed at the end and exit status 1 if there was one.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Sequence

import ray

import gascn
import gascn.ray as gr


def _init(args: argparse.Namespace) -> None:
    if ray.is_initialized():  # called from a program that already joined a cluster
        return
    if args.address:
        ray.init(address=args.address, log_to_driver=False)
    else:
        ray.init(num_cpus=args.num_cpus, num_gpus=args.num_gpus, log_to_driver=False)


def _complete(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    jobs, root = gr.plan(args.input, args.out_dir, args.format)
    todo = [src for src, out in jobs if args.overwrite or not out.is_file()]
    done_before = len(jobs) - len(todo)
    summary = gr.WriteSummary(skipped=done_before)
    if todo:
        _init(args)
        ds = gr.read_point_clouds(todo)
        completed = gr.complete(
            ds,
            args.model,
            actors=args.actors,
            threads=args.threads,
            batch_size=args.batch_size,
            gpus_per_actor=args.gpus_per_actor,
            device=args.device,
            precision=args.precision,
        )
        run = gr.write_completions(
            completed, args.out_dir, args.format, root=root, overwrite=args.overwrite
        )
        summary.written = run.written
        summary.skipped += run.skipped
        summary.failed = run.failed
    summary.seconds = time.perf_counter() - start
    if args.json:
        d = summary.to_dict()
        d.update(inputs=len(jobs), out_dir=os.path.abspath(args.out_dir), actors=args.actors)
        print(json.dumps(d))
    else:
        head, *fails = str(summary).splitlines()
        print(f"{head} -> {args.out_dir}")
        for line in fails:
            print(line, file=sys.stderr)
    return 1 if summary.failed else 0


def _eval(args: argparse.Namespace) -> int:
    _init(args)
    table = gr.evaluate(
        gr.read_point_clouds(args.pred), gr.read_point_clouds(args.gt), tau=args.tau
    )
    if args.json:
        print(json.dumps(table.to_dict()))
    else:
        print(table.to_markdown() if args.markdown else _plain(table), end="")
        for key, reason in table.failures:
            print(f"failed: {key}: {reason}" if key not in reason else f"failed: {reason}",
                  file=sys.stderr)
    return 0 if table.overall.objects else 1


def _plain(table: gr.EvalTable) -> str:
    lines = [f"{'category':<24} {'n':>6} {'CD-L1 x1e3':>11} {'CD-L2 x1e4':>11} {'F@' + format(table.tau, 'g'):>8}"]
    rows = list(table.categories.items()) + [("overall", table.overall)]
    for name, m in rows:
        lines.append(
            f"{name:<24} {m.objects:>6} {m.cd_l1 * 1e3:>11.3f} {m.cd_l2 * 1e4:>11.3f} {m.f_score:>8.3f}"
        )
    return "\n".join(lines) + "\n"


def _cluster_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--address",
        help="the Ray cluster to join: 'auto' (the one `ray start` made on this node) or "
        "HOST:PORT; default: start a local one",
    )
    p.add_argument("--num-cpus", type=int, help="CPUs of a local cluster (default: all)")
    p.add_argument("--num-gpus", type=int, help="GPUs of a local cluster (default: all)")


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m gascn.ray", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="command", required=True)

    c = sub.add_parser("complete", help="complete a file, folder or glob of scans into OUT_DIR")
    c.add_argument("input", help="a point-cloud file, a folder (recursive) or a quoted glob")
    c.add_argument("out_dir", help="output folder (the input's layout, one file per scan)")
    _cluster_args(c)
    c.add_argument("--actors", type=int, default=1, help="completion actors (default 1)")
    c.add_argument("--threads", type=int, default=1, help="libtorch threads per actor (default 1)")
    c.add_argument("--batch-size", type=int, default=8, help="clouds per forward pass (default 8)")
    c.add_argument("--gpus-per-actor", type=float,
                   help="GPUs per actor (default: 1 on a cluster with GPUs, else 0)")
    c.add_argument("--model", help="checkpoint (default: the bundled model)")
    c.add_argument("--device", default="auto", help="auto | cpu | cuda | cuda:N (default auto)")
    c.add_argument("--precision", default="fp32", help="fp32 | bf16 (default fp32)")
    c.add_argument("--format", default="ply", help="output format (default ply, with normals)")
    c.add_argument("--overwrite", action="store_true", help="rewrite outputs that exist")
    c.add_argument("--json", action="store_true", help="print the summary as JSON")
    c.set_defaults(run=_complete)

    e = sub.add_parser("eval", help="score completions against ground truth (PCN layout)")
    e.add_argument("pred", help="completions: OUT/<category>/<model>/<view>.ply")
    e.add_argument("gt", help="ground truth: .../complete/<category>/<model>.pcd")
    _cluster_args(e)
    e.add_argument("--tau", type=float, default=0.01, help="F-score threshold (default 0.01)")
    fmt = e.add_mutually_exclusive_group()
    fmt.add_argument("--json", action="store_true", help="the table as JSON")
    fmt.add_argument("--markdown", action="store_true", help="the paper's Table 1 layout")
    e.set_defaults(run=_eval)

    args = ap.parse_args(argv)
    if getattr(args, "actors", 1) < 1 or getattr(args, "threads", 1) < 1:
        ap.error("--actors and --threads must be at least 1")
    try:
        return int(args.run(args))
    except (gascn.GascnError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

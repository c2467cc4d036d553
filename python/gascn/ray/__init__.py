"""Batch completion and evaluation over a Ray cluster, with Ray Data.

The optional extra ``pip install 'gascn[ray]'`` adds Ray; nothing else in gascn needs it.
Ray does the scheduling, the data movement and the fault tolerance; this module adds only
what is gascn's: reading our point-cloud formats, the model in an actor pool, atomic
resumable writes and the metric table.

A job is a pipeline of Ray Data stages, streamed (no stage waits for the previous one to
finish, and no stage holds the whole dataset)::

    read_point_clouds(paths)          tasks: file bytes -> {path, points, float64, error}
      -> complete(ds, actors=N)       actor pool: one model per actor, batches of clouds
      -> write_completions(ds, out)   tasks: one atomic file per cloud, existing ones skipped

or, from a shell, ``python -m gascn.ray complete INPUT OUT_DIR --address auto``.

Rows are dicts of NumPy values. A cloud that cannot be read or completed is never an
exception that stops the job: its row carries the reason in ``error`` (empty for good rows)
and empty (0, 3) arrays, and the writer lists it as a failure.

Positions (``points``, ``fine``, ``coarse``) travel as float64 arrays whatever the file
stored: Arrow, under Ray Data, cannot hold float32 and float64 tensors in one column, and a
job may mix both. float64 holds every float32 value exactly; the ``float64`` column says which
clouds were float64, and the writer stores the others as float32 — the precision rule of
``gascn-cli`` (float64 in, float64 out, no digits lost far from the origin).

Results are those of the single-machine path: each cloud's completion depends only on the
cloud and the :class:`gascn.Completer` settings (its resampling is seeded per cloud), so
``gascn-cli complete DIR --out-dir OUT`` and this module write the same points (to float
tolerance: the network may batch clouds differently).
"""

from __future__ import annotations

import glob as _glob
import math
import os
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import gascn

try:
    import ray
    import ray.data
except ImportError:  # pragma: no cover - exercised only without the extra
    # Raised inside the handler, so the missing module's own error stays chained.
    raise ImportError("gascn.ray needs Ray Data: pip install 'gascn[ray]' (or 'ray[data]>=2.60')")

__all__ = [
    "CLOUD_EXTENSIONS",
    "Completer",
    "EvalTable",
    "MetricMeans",
    "WriteSummary",
    "actor_resources",
    "complete",
    "evaluate",
    "object_key",
    "output_path",
    "plan",
    "read_point_clouds",
    "view_key",
    "write_completions",
]

#: Extensions of the point-cloud files a folder contributes (as ``gascn-cli complete``).
CLOUD_EXTENSIONS: tuple[str, ...] = ("ply", "pcd", "npy", "xyz", "txt", "pts")

#: CPUs reserved by each reading, parsing and writing task. They wait on storage more than
#: they compute; reserving a whole CPU each would leave none for the actors on a small
#: cluster (Ray Data then backpressures the reads and the job stalls).
IO_CPUS = 0.25

# An empty cloud (rows with an error), float64 as every position column is.
_EMPTY = np.zeros((0, 3), dtype=np.float64)
_EMPTY_NORMALS = np.zeros((0, 3), dtype=np.float32)

Batch = dict[str, Any]


def _udf(fn: Callable[..., Batch]) -> Any:
    """`fn` as a Ray Data UDF. Ray types UDFs over all its batch formats (Arrow, pandas,
    NumPy); ours take and return the NumPy one, the dict Ray gives by default."""
    return fn


def _empty() -> NDArray[np.float64]:
    return _EMPTY.copy()


def _positions(a: Any) -> NDArray[np.float64]:
    """Positions as the float64 array every position column holds (exact for float32)."""
    return np.asarray(a, dtype=np.float64)


# --- reading -------------------------------------------------------------------------------


def _parse_row(row: dict[str, Any]) -> dict[str, Any]:
    path = str(row["path"])
    try:
        cloud = gascn.read_point_cloud_bytes(bytes(row["bytes"]), path)
        wide = cloud.points.dtype == np.float64
        return {"path": path, "points": _positions(cloud.points), "float64": wide, "error": ""}
    except Exception as e:  # noqa: BLE001 - every failure becomes the row's error
        return {"path": path, "points": _empty(), "float64": False, "error": _reason(path, e)}


def _reason(path: str, e: BaseException) -> str:
    """The message of `e`, naming `path` (gascn's errors already do)."""
    msg = str(e) or type(e).__name__
    return msg if path in msg else f"{path}: {msg}"


def read_point_clouds(
    paths: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
    *,
    io_cpus: float = IO_CPUS,
    **read_args: Any,
) -> ray.data.Dataset:
    """A Ray Dataset of point clouds, one row per file: ``{path, points, float64, error}``.

    Files are fetched by Ray's ``read_binary_files`` (local paths, or any filesystem Ray
    reads: ``s3://``, ``gs://``, NFS mounts) and parsed by gascn's own readers (PLY, PCD, NPY,
    XYZ) in Ray tasks. A folder contributes its files with a point-cloud extension
    (:data:`CLOUD_EXTENSIONS`), recursively.

    Args:
        paths: files and folders (a path or a list of them).
        io_cpus: CPUs reserved by each read task (see :data:`IO_CPUS`).
        **read_args: passed to ``ray.data.read_binary_files`` (``filesystem``,
            ``override_num_blocks``, ...).

    Returns:
        A lazy Dataset. ``path`` (str) is the file; ``points`` float64 (N, 3), in the file's
        units (exactly the file's values, float32 or float64); ``float64`` (bool) whether the
        file stores float64 coordinates (its completion is then written as float64);
        ``error`` is "" or, for a file that could not be parsed (malformed, empty, a NaN
        coordinate, ...), the reason naming the file, with ``points`` empty (0, 3).
    """
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    ds = ray.data.read_binary_files(
        [os.fspath(p) for p in paths],
        include_paths=True,
        file_extensions=list(CLOUD_EXTENSIONS),
        num_cpus=io_cpus,
        **read_args,
    )
    return ds.map(_parse_row, num_cpus=io_cpus)


# --- completing ----------------------------------------------------------------------------


class Completer:
    """A :class:`gascn.Completer` as the callable class of ``Dataset.map_batches``.

    Ray builds one per actor (the model is loaded once per actor, then serves every batch
    sent to it) and calls it on batches of ``{path, points[, float64][, error]}`` rows, as made by
    :func:`read_point_clouds`. :func:`complete` wires it into an actor pool; use it directly
    for a pipeline of your own::

        ds.map_batches(gascn.ray.Completer, fn_constructor_kwargs={"threads": 2},
                       compute=ray.data.ActorPoolStrategy(size=4), num_cpus=2, batch_size=8)

    Args:
        model: a checkpoint path, or None for the bundled default model.
        device: ``"auto"`` (CUDA when the actor sees a GPU), ``"cpu"``, ``"cuda"``,
            ``"cuda:N"``.
        threads: libtorch threads of this actor's process (:func:`gascn.set_num_threads`);
            None keeps libtorch's default (Ray sets ``OMP_NUM_THREADS`` to the actor's CPUs).
        input_points, up, precision, batch_size, seed: as :class:`gascn.Completer`.

    Output rows: ``path`` (str), ``fine`` float64 (F, 3) and ``normals`` float32 (F, 3) (empty
    for a folding-decoder model), ``coarse`` float64 (M, 3), all in the input's units and
    frame (mapped back in float64), ``float64`` (passed through; without that input column,
    whether the input array was float64), and ``error`` ("" or the reason; then the arrays
    are empty).
    """

    def __init__(
        self,
        model: str | os.PathLike[str] | None = None,
        *,
        device: str = "auto",
        threads: int | None = None,
        input_points: int | None = 2048,
        up: Sequence[float] | None = None,
        precision: str = "fp32",
        batch_size: int = 8,
        seed: int = 0,
    ) -> None:
        if threads is not None:
            gascn.set_num_threads(threads)
        self.completer = gascn.Completer(
            model,
            device=device,
            input_points=input_points,
            up=up,
            precision=precision,
            batch_size=batch_size,
            seed=seed,
        )

    def __call__(self, batch: Batch) -> Batch:
        paths = [str(p) for p in batch["path"]]
        clouds = list(batch["points"])
        errors = [str(e) for e in batch["error"]] if "error" in batch else [""] * len(paths)
        if "float64" in batch:
            wide = [bool(w) for w in batch["float64"]]
        else:
            wide = [np.asarray(c).dtype == np.float64 for c in clouds]
        todo = [i for i, e in enumerate(errors) if not e]
        fine: list[NDArray[np.float64]] = [_empty() for _ in paths]
        normals: list[NDArray[np.float32]] = [_EMPTY_NORMALS.copy() for _ in paths]
        coarse: list[NDArray[np.float64]] = [_empty() for _ in paths]
        if todo:
            results = self.completer.complete_batch([clouds[i] for i in todo], errors="return")
            for i, r in zip(todo, results):
                if isinstance(r, gascn.GascnError):
                    errors[i] = _reason(paths[i], r)
                    continue
                # A float32 cloud given as float64 completes to the float64 answer whose
                # float32 rounding is the float32 answer, so the writer's cast is exact.
                fine[i] = _positions(r.fine)
                coarse[i] = _positions(r.coarse)
                if r.normals is not None:
                    normals[i] = np.asarray(r.normals)
        return {
            "path": np.array(paths, dtype=object),
            "fine": fine,
            "normals": normals,
            "coarse": coarse,
            "float64": np.array(wide, dtype=bool),
            "error": np.array(errors, dtype=object),
        }


def _cluster_resources() -> dict[str, float]:
    if not ray.is_initialized():
        ray.init()
    resources = ray.cluster_resources()  # type: ignore[no-untyped-call]
    return {k: float(v) for k, v in resources.items()}


def actor_resources(
    actors: int,
    threads: int,
    gpus_per_actor: float | None = None,
    resources: dict[str, float] | None = None,
) -> dict[str, float]:
    """The Ray resources each completion actor reserves: ``{"num_cpus", "num_gpus"}``.

    An actor reserves its ``threads`` CPUs, and one GPU when the cluster has GPUs (unless
    ``gpus_per_actor`` says otherwise). On a cluster too small for that plus the read and
    write tasks, the CPUs are scaled down so the actors leave one CPU to the I/O tasks:
    Ray's resources are reservations, not limits, so the actors still run ``threads``
    threads each; without the scaling Ray Data would starve the reads and the job would stall.

    Args:
        actors: actors in the pool (>= 1).
        threads: libtorch threads per actor (>= 1).
        gpus_per_actor: GPUs per actor; None: 1 when the cluster has GPUs, else 0.
        resources: the cluster's total resources (default: ``ray.cluster_resources()``).
    """
    if actors < 1 or threads < 1:
        raise ValueError(f"actors={actors}, threads={threads}: both must be at least 1")
    total = resources if resources is not None else _cluster_resources()
    cpus = float(total.get("CPU", 0.0))
    gpus = float(total.get("GPU", 0.0))
    if gpus_per_actor is None:
        gpus_per_actor = 1.0 if gpus >= 1 else 0.0
    per_actor = float(threads)
    if cpus > 0 and actors * per_actor > cpus - 1:
        per_actor = max((cpus - 1) / actors, 0.1) if cpus > 1 else cpus / (2 * actors)
        per_actor = math.floor(per_actor * 100) / 100
    return {"num_cpus": per_actor, "num_gpus": gpus_per_actor}


def complete(
    ds: ray.data.Dataset,
    model: str | os.PathLike[str] | None = None,
    *,
    actors: int = 1,
    threads: int = 1,
    batch_size: int = 8,
    gpus_per_actor: float | None = None,
    **completer_args: Any,
) -> ray.data.Dataset:
    """Completes every cloud of ``ds`` in a pool of ``actors`` :class:`Completer` actors.

    Args:
        ds: rows ``{path, points[, error]}`` (:func:`read_point_clouds`).
        model: a checkpoint path (readable by every node), or None for the bundled model.
        actors: actors in the pool; each loads the model once.
        threads: libtorch threads per actor (and the CPUs it reserves; see
            :func:`actor_resources`).
        batch_size: clouds per call of an actor (and per forward pass of the network).
        gpus_per_actor: GPUs per actor; None: 1 on a cluster with GPUs, else 0.
        **completer_args: ``device``, ``input_points``, ``up``, ``precision``, ``seed`` of
            :class:`Completer`.

    Returns:
        A lazy Dataset of ``{path, fine, normals, coarse, float64, error}`` rows.
    """
    res = actor_resources(actors, threads, gpus_per_actor)
    kwargs = dict(completer_args, model=model, threads=threads, batch_size=batch_size)
    return ds.map_batches(
        Completer,
        fn_constructor_kwargs=kwargs,
        compute=ray.data.ActorPoolStrategy(size=actors),
        batch_size=batch_size,
        num_cpus=res["num_cpus"],
        num_gpus=res["num_gpus"],
    )


# --- writing -------------------------------------------------------------------------------

_FORMAT_EXTENSIONS = {
    "ply": "ply",
    "ply-le": "ply",
    "ply-be": "ply",
    "ply-ascii": "ply",
    "pcd": "pcd",
    "pcd-binary": "pcd",
    "pcd-ascii": "pcd",
    "pcd-compressed": "pcd",
    "npy": "npy",
    "xyz": "xyz",
}


def _extension(format: str) -> str:
    try:
        return _FORMAT_EXTENSIONS[format.strip().lower()]
    except KeyError:
        raise gascn.InvalidArgumentError(
            f"format {format!r}: expected one of {', '.join(_FORMAT_EXTENSIONS)}"
        ) from None


def output_path(
    path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    root: str | os.PathLike[str] | None = None,
    format: str = "ply",
) -> Path:
    """Where the completion of ``path`` goes: the layout of ``gascn-cli complete --out-dir``.

    Under ``root`` (the input folder), the file's path relative to it is kept; otherwise only
    its name. The extension becomes the format's (``scans/a/b.pcd`` -> ``OUT/a/b.ply``).
    """
    p = Path(path)
    rel = Path(p.name)
    if root is not None:
        try:
            rel = p.resolve().relative_to(Path(root).resolve())
        except ValueError:
            pass
    return Path(out_dir) / rel.with_suffix("." + _extension(format))


def _remove_stale_temps(output: Path) -> None:
    """Removes temporary files a killed job left beside ``output`` (``.NAME.tmp-PID-N``)."""
    prefix = f".{output.name}.tmp-"
    try:
        for entry in os.scandir(output.parent):
            if entry.name.startswith(prefix):
                try:
                    os.remove(entry.path)
                except OSError:
                    pass
    except OSError:
        pass


def _write_batch(
    batch: Batch, *, out_dir: str, root: str | None, format: str, overwrite: bool
) -> Batch:
    paths = [str(p) for p in batch["path"]]
    outputs: list[str] = []
    status: list[str] = []
    reasons: list[str] = []
    for i, path in enumerate(paths):
        out = output_path(path, out_dir, root, format)
        outputs.append(str(out))
        error = str(batch["error"][i]) if "error" in batch else ""
        if error:
            status.append("failed")
            reasons.append(error)
            continue
        if not overwrite and out.is_file():
            status.append("skipped")
            reasons.append("")
            continue
        try:
            normals = np.asarray(batch["normals"][i]) if "normals" in batch else _EMPTY_NORMALS
            fine = np.asarray(batch["fine"][i])
            # float64 only where the input was (the precision rule); float32 otherwise.
            wide = bool(batch["float64"][i]) if "float64" in batch else fine.dtype == np.float64
            if not wide:
                fine = fine.astype(np.float32)
            out.parent.mkdir(parents=True, exist_ok=True)
            _remove_stale_temps(out)
            gascn.write_point_cloud(
                out,
                fine,
                normals=normals if len(normals) else None,
                format=format,
            )
            status.append("written")
            reasons.append("")
        except Exception as e:  # noqa: BLE001 - a failed write is the row's failure
            status.append("failed")
            reasons.append(_reason(path, e))
    return {
        "path": np.array(paths, dtype=object),
        "output": np.array(outputs, dtype=object),
        "status": np.array(status, dtype=object),
        "reason": np.array(reasons, dtype=object),
    }


@dataclass
class WriteSummary:
    """What :func:`write_completions` (or ``python -m gascn.ray complete``) did."""

    #: Outputs written by this run.
    written: int = 0
    #: Inputs whose output already existed (a rerun resumes), left as they were.
    skipped: int = 0
    #: ``(input path, reason)`` of every input that could not be read, completed or written.
    failed: list[tuple[str, str]] = field(default_factory=list)
    #: Wall time of the run, seconds.
    seconds: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """The summary as JSON-ready values (the keys of ``gascn-cli complete --json``)."""
        return {
            "completed": self.written,
            "skipped": self.skipped,
            "failed": [{"input": p, "reason": r} for p, r in self.failed],
            "seconds": self.seconds,
        }

    def __str__(self) -> str:
        lines = [
            f"completed {self.written}, skipped {self.skipped} (already done), "
            f"failed {len(self.failed)} in {self.seconds:.1f} s"
        ]
        lines += [f"failed: {r}" for _, r in self.failed]
        return "\n".join(lines)


def write_completions(
    ds: ray.data.Dataset,
    out_dir: str | os.PathLike[str],
    format: str = "ply",
    *,
    root: str | os.PathLike[str] | None = None,
    overwrite: bool = False,
    io_cpus: float = IO_CPUS,
) -> WriteSummary:
    """Writes each completed cloud of ``ds`` to its own file under ``out_dir`` and runs the job.

    Every file is written atomically (a temporary file, then a rename), by the Ray task that
    holds the row, so an output that exists is complete: a killed job loses only the clouds
    in flight, and rerunning the same command skips the outputs already there (unless
    ``overwrite``). The skip happens at write time, after the cloud was completed: to avoid
    the work too, read only the inputs whose output is missing (:func:`plan` pairs them, as
    ``python -m gascn.ray complete`` does). ``out_dir`` must be a filesystem every worker
    node sees (NFS, a shared volume) or the job's single node.

    Args:
        ds: rows ``{path, fine, normals[, float64][, error]}`` (:func:`complete`); ``fine`` is
            written as float32 unless the row's ``float64`` is true (without that column, as
            its own dtype).
        out_dir: the output folder (created as needed).
        format: the output format, any name :func:`gascn.write_point_cloud` accepts (``ply``
            keeps the normals).
        root: the input folder whose layout the outputs mirror (:func:`output_path`).
        overwrite: rewrite outputs that exist.
        io_cpus: CPUs reserved by each write task.

    Returns:
        The counts and every failure with its reason. Raises only for a bad ``format`` or
        when Ray itself fails.
    """
    _extension(format)
    start = time.perf_counter()
    out_dir = os.path.abspath(os.fspath(out_dir))
    os.makedirs(out_dir, exist_ok=True)
    statuses = ds.map_batches(
        _udf(_write_batch),
        fn_kwargs={
            "out_dir": out_dir,
            "root": None if root is None else os.path.abspath(os.fspath(root)),
            "format": format,
            "overwrite": overwrite,
        },
        num_cpus=io_cpus,
    ).select_columns(["path", "status", "reason"])
    summary = WriteSummary()
    for row in statuses.iter_rows():
        if row["status"] == "written":
            summary.written += 1
        elif row["status"] == "skipped":
            summary.skipped += 1
        else:
            summary.failed.append((str(row["path"]), str(row["reason"])))
    summary.failed.sort()
    summary.seconds = time.perf_counter() - start
    return summary


def plan(
    input: str | os.PathLike[str], out_dir: str | os.PathLike[str], format: str = "ply"
) -> tuple[list[tuple[str, Path]], str | None]:
    """The ``(input, output)`` pairs of a job over a file, a folder or a glob, sorted by input,
    and the root the outputs mirror (the folder; None for a file or a glob).

    As ``gascn-cli complete``: a folder contributes its point-cloud files recursively (an
    ``out_dir`` inside it is never read back); a glob its matching files, by name; two inputs
    that would write one output are an error.
    """
    spec = os.fspath(input)
    p = Path(spec)
    out_abs = Path(out_dir).resolve()
    root: str | None = None
    if p.is_dir():
        root = str(p.resolve())
        files = []
        for dirpath, dirnames, filenames in os.walk(p):
            here = Path(dirpath).resolve()
            dirnames[:] = [d for d in dirnames if (here / d).resolve() != out_abs]
            if here == out_abs:
                continue
            files += [
                str((here / f))
                for f in filenames
                if Path(f).suffix.lower().lstrip(".") in CLOUD_EXTENSIONS
            ]
    elif p.is_file():
        files = [str(p.resolve())]
    elif any(c in spec for c in "*?["):
        files = [str(Path(m).resolve()) for m in _glob.glob(spec) if Path(m).is_file()]
        if not files:
            raise FileNotFoundError(f"{spec}: the glob matches no file")
    else:
        raise FileNotFoundError(f"{spec}: no such file or folder")
    jobs = sorted((f, output_path(f, out_dir, root, format)) for f in set(files))
    seen: dict[Path, str] = {}
    for f, out in jobs:
        if out in seen:
            raise gascn.InvalidArgumentError(
                f"{seen[out]} and {f} would both write {out}; complete them in separate jobs"
            )
        seen[out] = f
    return jobs, root


# --- evaluating ----------------------------------------------------------------------------


def view_key(path: str) -> str:
    """``category/model`` of a partial view in the PCN layout
    (``.../partial/<category>/<model>/00.pcd``, or its completion ``OUT/<category>/<model>/00.ply``).
    """
    p = Path(path)
    return f"{p.parent.parent.name}/{p.parent.name}"


def object_key(path: str) -> str:
    """``category/model`` of a ground-truth cloud in the PCN layout
    (``.../complete/<category>/<model>.pcd``)."""
    p = Path(path)
    return f"{p.parent.name}/{p.stem}"


@dataclass
class MetricMeans:
    """Means of the three metrics over a set of predictions, in the clouds' units."""

    cd_l1: float = 0.0
    cd_l2: float = 0.0
    f_score: float = 0.0
    #: Predictions averaged.
    objects: int = 0


@dataclass
class EvalTable:
    """The paper's Table 1 for a dataset: means per category and overall (as ``gascn-cli eval``)."""

    tau: float
    categories: dict[str, MetricMeans]
    #: Means over all scored predictions.
    overall: MetricMeans
    #: Unweighted mean of the category means.
    category_mean: MetricMeans
    #: ``(key, reason)`` of predictions that could not be scored (an error row, no ground
    #: truth, a ground truth that failed to read).
    failures: list[tuple[str, str]]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values, the schema of ``gascn-cli eval --json``'s table."""

        def m(x: MetricMeans) -> dict[str, Any]:
            return {"cd_l1": x.cd_l1, "cd_l2": x.cd_l2, "f_score": x.f_score, "objects": x.objects}

        return {
            "tau": self.tau,
            "frame": "dataset",
            "categories": {c: m(v) for c, v in self.categories.items()},
            "overall": m(self.overall),
            "category_mean": m(self.category_mean),
            "failures": [list(f) for f in self.failures],
        }

    def to_markdown(self) -> str:
        """A row per metric (CD-L1 ×1e3, CD-L2 ×1e4, F-score@τ), a column per category, then
        the overall mean: the layout of ``gascn-cli eval --markdown``."""
        cats = sorted(self.categories)
        lines = [
            "| metric |" + "".join(f" {c} |" for c in cats) + " overall |",
            "|---|" + "---:|" * (len(cats) + 1),
        ]
        rows: list[tuple[str, Callable[[MetricMeans], float]]] = [
            ("CD-L1 ×1e3", lambda x: x.cd_l1 * 1e3),
            ("CD-L2 ×1e4", lambda x: x.cd_l2 * 1e4),
            (f"F-score@{self.tau:g}", lambda x: x.f_score),
        ]
        for name, f in rows:
            cells = "".join(f" {f(self.categories[c]):.3f} |" for c in cats)
            lines.append(f"| {name} |{cells} **{f(self.overall):.3f}** |")
        return "\n".join(lines) + "\n"


def _keyed(batch: Batch, *, key: Callable[[str], str], role: str) -> Batch:
    # A completion's cloud is `fine`; a cloud read from a file (ground truth, or completions
    # read back) is `points`. Decided per batch: asking a lazy Dataset for its columns first
    # would run its pipeline (the network) an extra time.
    column = "fine" if "fine" in batch else "points"
    paths = [str(p) for p in batch["path"]]
    errors = [str(e) for e in batch["error"]] if "error" in batch else [""] * len(paths)
    return {
        "key": np.array([key(p) for p in paths], dtype=object),
        "role": np.array([role] * len(paths), dtype=object),
        "path": np.array(paths, dtype=object),
        # Predictions and ground truths meet in one column, and Ray would type a batch of
        # equal-sized clouds as a fixed-shape tensor ([16384, 3] here, [4096, 3] there) that
        # the shuffle cannot concatenate: the positions travel as raw float64 bytes instead.
        "points": np.array([_positions(p).tobytes() for p in batch[column]], dtype=object),
        "error": np.array(errors, dtype=object),
    }


def _score_group(group: Batch, *, tau: float) -> Batch:
    keys = [str(k) for k in group["key"]]
    roles = [str(r) for r in group["role"]]
    errors = [str(e) for e in group["error"]]
    points = [np.frombuffer(bytes(b), dtype=np.float64).reshape(-1, 3) for b in group["points"]]
    key = keys[0] if keys else ""
    gts = [i for i, r in enumerate(roles) if r == "gt"]
    preds = [i for i, r in enumerate(roles) if r == "pred"]
    out: dict[str, list[Any]] = {
        k: [] for k in ("key", "category", "path", "cd_l1", "cd_l2", "f_score", "error")
    }

    def emit(path: str, m: dict[str, Any] | None, error: str) -> None:
        out["key"].append(key)
        out["category"].append(key.split("/")[0])
        out["path"].append(path)
        out["cd_l1"].append(m["cd_l1"] if m else math.nan)
        out["cd_l2"].append(m["cd_l2"] if m else math.nan)
        out["f_score"].append(m["f_score"] if m else math.nan)
        out["error"].append(error)

    gt_error = ""
    if not gts:
        gt_error = f"{key}: no ground truth"
    elif len(gts) > 1:
        gt_error = f"{key}: {len(gts)} ground-truth clouds"
    elif errors[gts[0]]:
        gt_error = f"{key}: ground truth: {errors[gts[0]]}"
    for i in preds:
        path = str(group["path"][i])
        if errors[i]:
            emit(path, None, errors[i])
        elif gt_error:
            emit(path, None, gt_error)
        else:
            try:
                emit(path, dict(gascn.metrics(points[i], points[gts[0]], tau=tau)), "")
            except Exception as e:  # noqa: BLE001 - an unscorable pair is listed, not fatal
                emit(path, None, _reason(path, e))
    return {
        "key": np.array(out["key"], dtype=object),
        "category": np.array(out["category"], dtype=object),
        "path": np.array(out["path"], dtype=object),
        "cd_l1": np.array(out["cd_l1"], dtype=np.float64),
        "cd_l2": np.array(out["cd_l2"], dtype=np.float64),
        "f_score": np.array(out["f_score"], dtype=np.float64),
        "error": np.array(out["error"], dtype=object),
    }


def _means(rows: Iterable[dict[str, Any]]) -> MetricMeans:
    m = MetricMeans()
    for r in rows:
        m.cd_l1 += float(r["cd_l1"])
        m.cd_l2 += float(r["cd_l2"])
        m.f_score += float(r["f_score"])
        m.objects += 1
    if m.objects:
        m.cd_l1 /= m.objects
        m.cd_l2 /= m.objects
        m.f_score /= m.objects
    return m


def evaluate(
    ds_pred: ray.data.Dataset,
    ds_gt: ray.data.Dataset,
    *,
    tau: float = 0.01,
    pred_key: Callable[[str], str] = view_key,
    gt_key: Callable[[str], str] = object_key,
    io_cpus: float = IO_CPUS,
) -> EvalTable:
    """CD-L1, CD-L2 and F-score@τ of every prediction against its ground truth, per category
    and overall, computed in Ray tasks (the Chamfer distances run where the data is; only
    one row of three numbers per prediction comes back to the driver).

    Predictions and ground truths are paired by key: ``pred_key(path)`` and ``gt_key(path)``,
    by default ``category/model`` of the PCN layout (:func:`view_key`, :func:`object_key`);
    the category is the key's first part. Each prediction row is one sample of the means:
    give one view per object for the PCN protocol (``gascn-cli eval`` completes view 00).

    Args:
        ds_pred: rows ``{path, fine[, error]}`` (:func:`complete`), or ``{path, points[,
            error]}`` (completions read back with :func:`read_point_clouds`).
        ds_gt: rows ``{path, points[, error]}`` (:func:`read_point_clouds` of ``complete/``).
        tau: the F-score threshold, in the clouds' units (0.01: 1 cm in metres, or PCN's F@1 %
            in ShapeNet's unit frame).
        pred_key, gt_key: map a row's path to its key (top-level functions, so Ray can ship
            them to the workers).
        io_cpus: CPUs reserved by each keying task (scoring tasks take one CPU each).

    Returns:
        The :class:`EvalTable`; predictions that cannot be scored are in its ``failures``.
    """
    if not (tau > 0 and math.isfinite(tau)):
        raise gascn.InvalidArgumentError(f"tau = {tau}: must be positive and finite")
    pred = ds_pred.map_batches(
        _udf(_keyed),
        fn_kwargs={"key": pred_key, "role": "pred"},
        num_cpus=io_cpus,
    )
    gt = ds_gt.map_batches(
        _udf(_keyed),
        fn_kwargs={"key": gt_key, "role": "gt"},
        num_cpus=io_cpus,
    )
    scores = (
        pred.union(gt)
        .groupby("key")
        .map_groups(_udf(_score_group), fn_kwargs={"tau": tau})
        .select_columns(["key", "category", "cd_l1", "cd_l2", "f_score", "error"])
    )
    good: list[dict[str, Any]] = []
    failures: list[tuple[str, str]] = []
    for row in scores.iter_rows():
        if row["error"]:
            failures.append((str(row["key"]), str(row["error"])))
        else:
            good.append(row)
    by_cat: dict[str, list[dict[str, Any]]] = {}
    for r in good:
        by_cat.setdefault(str(r["category"]), []).append(r)
    categories = {c: _means(rs) for c, rs in sorted(by_cat.items())}
    overall = _means(good)
    n = max(len(categories), 1)
    category_mean = MetricMeans(
        cd_l1=sum(m.cd_l1 for m in categories.values()) / n,
        cd_l2=sum(m.cd_l2 for m in categories.values()) / n,
        f_score=sum(m.f_score for m in categories.values()) / n,
        objects=overall.objects,
    )
    return EvalTable(
        tau=tau,
        categories=categories,
        overall=overall,
        category_mean=category_mean,
        failures=sorted(failures),
    )

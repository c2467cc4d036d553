"""Installs a built gascn wheel into a fresh, empty venv and checks that it works there.

Run by ``scripts/test-wheel`` (which builds the wheel first, and which ``scripts/check``
runs): ``python tests/wheel/check_install.py WHEEL [--project-venv .venv]``.

What it checks, offline:

1. A new venv is made (``python -m venv``, pip from ``ensurepip``) under a temporary folder,
   from the project venv's base interpreter, with no access to any other site-packages.
2. gascn's dependencies must be in it as ``pip install WHEEL`` would put them there: the
   wheel's own ``Requires-Dist`` (numpy, ``torch==2.15.0``) and their dependencies, resolved
   from the distributions installed in the project venv, are *hard-linked* file by file into
   the new venv's site-packages (with their ``.dist-info``). This replaces pip's download:
   torch with its CUDA wheels is ~5 GB, which CI cannot fetch on every run.
3. The wheel is installed with ``pip install --no-index --no-deps``, and ``pip check`` must
   find every requirement satisfied (so ``torch==2.15.0`` is really what the wheel needs).
4. A child process of the new venv's python, in isolated mode (``-I``: no ``PYTHONPATH``, no
   user site, not the current folder), with a clean environment (no ``LD_LIBRARY_PATH``),
   from a folder outside the repository: imports gascn, checks that no ``sys.path`` entry
   and no loaded module comes from the project venv or the repository, that libtorch was
   loaded from the new venv's ``torch/lib`` (the extension's ``$ORIGIN/../torch/lib`` rpath,
   not the build machine's absolute path: ``/proc/self/maps`` names the hard link it
   opened), and completes the bundled YCB scan with the bundled model.

What it cannot check: that pip resolves ``torch==2.15.0`` from PyPI (network, 5 GB). That is
the by-hand check in the README (``pip install dist/gascn-*.whl`` in an empty venv).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
SCAN = REPO / "examples" / "data" / "065-c_cups_partial.pcd"

# Runs inside the new venv. Prints one JSON line.
CHILD = r"""
import json, os, sys
forbidden = [os.path.realpath(p) for p in sys.argv[1:3]]
def under(path, root):
    path = os.path.realpath(path)
    return path == root or path.startswith(root + os.sep)
import gascn
import numpy as np
bad_path = [p for p in sys.path if p and any(under(p, f) for f in forbidden)]
bad_mods = sorted(
    name for name, m in list(sys.modules.items())
    if getattr(m, "__file__", None) and any(under(m.__file__, f) for f in forbidden)
)
libtorch = sorted({
    line.split(None, 5)[5].strip()
    for line in open("/proc/self/maps")
    if len(line.split(None, 5)) == 6 and "libtorch_cpu" in line
})
cloud = gascn.read_point_cloud(sys.argv[3])
out = gascn.Completer().complete(cloud.points)
print(json.dumps({
    "sys_path": sys.path, "bad_path": bad_path, "bad_modules": bad_mods,
    "gascn": gascn.__file__, "extension": gascn._gascn.__file__, "libtorch": libtorch,
    "fine": list(out.fine.shape), "normals": out.normals is not None,
    "finite": bool(np.isfinite(out.fine).all()), "version": gascn.__version__,
}))
"""


def run(
    cmd: list[str],
    *,
    env: dict[str, str] | None = None,
    cwd: Path | None = None,
    capture: bool = False,
) -> subprocess.CompletedProcess[str]:
    print("+", " ".join(c if len(c) < 200 else c[:60] + "..." for c in cmd), file=sys.stderr)
    res = subprocess.run(cmd, text=True, env=env, cwd=cwd, capture_output=capture)
    if res.returncode != 0:
        sys.exit(f"FAIL: exit status {res.returncode}\n{res.stdout or ''}{res.stderr or ''}")
    return res


def metadata_requires(wheel: Path) -> list[str]:
    import zipfile

    with zipfile.ZipFile(wheel) as z:
        name = next(n for n in z.namelist() if n.endswith(".dist-info/METADATA"))
        text = z.read(name).decode()
    return [line.split(":", 1)[1].strip() for line in text.splitlines() if line.startswith("Requires-Dist:")]


def closure(project_python: Path, requires: list[str]) -> list[dict[str, Any]]:
    """The installed distributions (in the project venv) that `requires` pulls in, with the
    files of each (from RECORD), resolved with the project venv's own packaging metadata."""
    script = r"""
import json, sys
from importlib import metadata
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
# (requirement, the extras its parent was asked for); a dist's requirements are followed once
# per extra it is asked with (torch asks for cuda-toolkit[cublas,cudart,cupti,...]).
todo = [(Requirement(r), "") for r in json.loads(sys.argv[1])]
done, found = set(), {}
while todo:
    req, parent_extra = todo.pop()
    if req.marker is not None and not req.marker.evaluate({"extra": parent_extra}):
        continue
    name = canonicalize_name(req.name)
    dist = metadata.distribution(req.name)
    if not req.specifier.contains(dist.version, prereleases=True):
        sys.exit(f"{req}: the project venv has {dist.version}")
    if name not in found:
        files = [str(f.locate()) for f in (dist.files or [])]
        found[name] = {"name": dist.metadata["Name"], "version": dist.version, "files": files,
                       "base": str(dist.locate_file(""))}
    for extra in {""} | set(req.extras):
        if (name, extra) in done:
            continue
        done.add((name, extra))
        todo += [(Requirement(r), extra) for r in (dist.requires or [])]
print(json.dumps(list(found.values())))
"""
    res = run([str(project_python), "-c", script, json.dumps(requires)], capture=True)
    dists: list[dict[str, Any]] = json.loads(res.stdout)
    return dists


def link_into(dists: list[dict[str, Any]], site: Path) -> tuple[int, str]:
    """Hard-links every file of `dists` into `site` (their path relative to their own
    site-packages kept); falls back to copying across filesystems. Returns (files, mode)."""
    count, mode = 0, "hard links"
    for d in dists:
        base = Path(str(d["base"]))
        for f in d["files"]:
            src = Path(str(f))
            try:
                rel = src.resolve().relative_to(base.resolve())
            except ValueError:
                continue  # scripts in bin/ and the like: not needed to import
            if not src.is_file():
                continue
            dst = site / rel
            dst.parent.mkdir(parents=True, exist_ok=True)
            if dst.exists():
                continue
            try:
                os.link(src, dst)
            except OSError:
                shutil.copy2(src, dst)
                mode = "copies"
            count += 1
    return count, mode


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("wheel", type=Path)
    ap.add_argument("--project-venv", type=Path, default=REPO / ".venv")
    ap.add_argument("--keep", action="store_true", help="keep the temporary venv")
    a = ap.parse_args()
    wheel = a.wheel.resolve()
    project_venv = a.project_venv.absolute()
    project_python = project_venv / "bin" / "python"
    base = subprocess.run(
        [str(project_python), "-c", "import sys; print(sys._base_executable)"],
        check=True, text=True, capture_output=True,
    ).stdout.strip()

    tmp = Path(tempfile.mkdtemp(prefix="gascn-wheel-"))
    try:
        venv = tmp / "venv"
        run([base, "-m", "venv", str(venv)])
        py = venv / "bin" / "python"
        site = Path(run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                        capture=True).stdout.strip())
        requires = metadata_requires(wheel)
        print(f"wheel {wheel.name} requires: {requires}", file=sys.stderr)
        dists = closure(project_python, requires)
        n, mode = link_into(dists, site)
        print(f"linked {len(dists)} dependency distributions ({n} files, {mode}): "
              + ", ".join(f"{d['name']}=={d['version']}" for d in dists), file=sys.stderr)
        env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp), "PIP_DISABLE_PIP_VERSION_CHECK": "1",
               "PIP_NO_INDEX": "1"}
        run([str(py), "-m", "pip", "install", "--quiet", "--no-index", "--no-deps", str(wheel)], env=env)
        run([str(py), "-m", "pip", "check"], env=env)
        work = tmp / "cwd"
        work.mkdir()
        res = run([str(py), "-I", "-c", CHILD, str(project_venv), str(REPO), str(SCAN)],
                  env=env, cwd=work, capture=True)
        got = json.loads(res.stdout.strip().splitlines()[-1])
        print(json.dumps(got, indent=1), file=sys.stderr)
        problems = []
        if got["bad_path"]:
            problems.append(f"sys.path reaches the project venv or the repository: {got['bad_path']}")
        if got["bad_modules"]:
            problems.append(f"modules loaded from the project venv or the repository: {got['bad_modules']}")
        if not Path(got["extension"]).resolve().is_relative_to(site.resolve()):
            problems.append(f"the extension is not the installed one: {got['extension']}")
        want_torch = (site / "torch" / "lib").resolve()
        if mode == "hard links" and not (
            got["libtorch"] and all(Path(p).parent == want_torch for p in got["libtorch"])
        ):
            problems.append(f"libtorch not loaded from {want_torch} (the $ORIGIN rpath): {got['libtorch']}")
        if got["fine"] != [16384, 3] or not got["normals"] or not got["finite"]:
            problems.append(f"unexpected completion: {got}")
        if problems:
            for p in problems:
                print("FAIL:", p, file=sys.stderr)
            return 1
        print(f"ok: {wheel.name} installs into an empty venv and completes a scan there "
              f"(fine {got['fine']}, libtorch from the venv's torch/lib)", file=sys.stderr)
        return 0
    finally:
        if a.keep:
            print(f"kept {tmp}", file=sys.stderr)
        else:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())

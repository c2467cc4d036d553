"""The installed package: import without torch, stubs, docstrings, version."""

from __future__ import annotations

import importlib.metadata
import inspect
import os
import subprocess
import sys
from pathlib import Path

import pytest

import gascn


def test_import_in_a_fresh_process_without_torch_or_ld_library_path() -> None:
    env = {k: v for k, v in os.environ.items() if k != "LD_LIBRARY_PATH"}
    code = (
        "import sys, numpy as np, gascn\n"
        "assert 'torch' not in sys.modules, 'gascn imported torch'\n"
        "idx, _ = gascn.knn(np.eye(3), 2)\n"
        "print(idx[:, 0].tolist())\n"
    )
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[0, 1, 2]"


def test_wheel_rpath_finds_torch_beside_it() -> None:
    """The extension's rpath names site-packages/torch/lib relative to itself (built with
    GASCN_RPATH_ORIGIN=../torch/lib, see pyproject.toml), so a wheel works wherever installed."""
    so = Path(gascn._gascn.__file__)
    try:
        dyn = subprocess.run(["readelf", "-d", str(so)], capture_output=True, text=True, check=True).stdout
    except FileNotFoundError:
        pytest.skip("readelf is not installed")
    assert "$ORIGIN/../torch/lib" in dyn, dyn
    assert (so.parent.parent / "torch" / "lib").is_dir()


def test_version() -> None:
    assert gascn.__version__ == importlib.metadata.version("gascn")


def test_public_api_is_documented() -> None:
    for name in gascn.__all__:
        obj = getattr(gascn, name)
        if callable(obj):
            assert inspect.getdoc(obj), name
    sig = inspect.signature(gascn.metrics)
    assert sig.parameters["tau"].default == 0.01
    assert str(inspect.signature(gascn.knn)) == "(points, k, include_self=True)"
    assert "Raises:" in (gascn.knn.__doc__ or "")
    assert gascn._gascn.__doc__ and "GIL" in gascn._gascn.__doc__


def test_stubs_match_the_module(tmp_path: Path) -> None:
    """`mypy.stubtest` holds python/gascn/_gascn.pyi (shipped with py.typed) to the module."""
    package = Path(gascn.__file__).parent
    assert (package / "py.typed").is_file() and (package / "_gascn.pyi").is_file()
    out = subprocess.run(
        [sys.executable, "-m", "mypy.stubtest", "gascn"],
        cwd=tmp_path,  # keeps .mypy_cache out of the repository
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stdout + out.stderr


def test_stubs_type_check_a_user_script(tmp_path: Path) -> None:
    script = tmp_path / "user.py"
    script.write_text(
        "import numpy as np\nimport gascn\n"
        "idx, d2 = gascn.knn(np.zeros((4, 3)), 2)\n"
        "m = gascn.metrics(idx.astype(np.float32), d2)\n"
        "x: float = m['cd_l1']\n"
        "n: int = m['n_pred']\n"
        "pc = gascn.read_point_cloud('a.ply')\n"
        "pts: np.ndarray = pc.points\n"
        "gascn.write_point_cloud('b.ply', pc, format='ply-ascii')\n"
        "try:\n    pass\nexcept gascn.GascnError as e:\n    raise SystemExit(str(e))\n"
        "bad: str = gascn.f_score(pts, pts)\n"
    )
    out = subprocess.run(
        [sys.executable, "-m", "mypy", "--strict", "--no-incremental", str(script)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    # Exactly one error: the deliberate `bad: str = float`.
    assert out.returncode == 1, out.stdout + out.stderr
    assert out.stdout.count("error:") == 1 and "user.py:14" in out.stdout, out.stdout


def test_package_docstring_example_runs() -> None:
    import doctest

    result = doctest.testmod(gascn, raise_on_error=False, verbose=False)
    assert result.attempted > 0 and result.failed == 0

"""The checkout the tests run in: its root and its `gascn-cli` binary."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def cli() -> Path:
    """The `gascn-cli` of this checkout: GASCN_CLI, else target/debug (built by `cargo test`;
    built here if absent)."""
    exe = os.environ.get("GASCN_CLI")
    if exe:
        return Path(exe)
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    path = target / "debug" / "gascn-cli"
    if not path.is_file():
        subprocess.run(["cargo", "build", "--quiet", "-p", "gascn-cli"], cwd=ROOT, check=True)
    return path

"""The CLI binary the Python tests call (one definition for every test file)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def cli() -> str:
    """The CLI binary: $MPCRL_BIN, else the release build of this checkout (required in CI)."""
    b = os.environ.get("MPCRL_BIN") or str(ROOT / "target" / "release" / "mpcrl")
    if not os.path.exists(b):
        if os.environ.get("CI"):
            pytest.fail(f"CI must have the CLI at {b} (cargo build --release)")
        pytest.skip(f"the CLI is not built at {b}: cargo build --release")
    return b

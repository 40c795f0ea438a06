"""A run's report as pandas frames."""

from __future__ import annotations

import json
import os
import warnings
from dataclasses import dataclass, field
from typing import Any, Optional

import pandas as pd

from . import _core
from ._core import InputError


@dataclass
class Report:
    """The tidy tables of a report folder (``mpcrl run --out DIR``) and its settings."""

    episodes: pd.DataFrame
    """One row per episode (episodes.csv)."""
    steps: Optional[pd.DataFrame]
    """One row per step (steps.csv; None when the folder keeps none)."""
    groups: pd.DataFrame
    """One row per group (groups.csv)."""
    settings: dict[str, Any] = field(default_factory=dict)
    """report.json's ``settings``."""
    provenance: dict[str, Any] = field(default_factory=dict)
    """report.json's ``provenance`` (the inputs' digests)."""
    report: dict[str, Any] = field(default_factory=dict, repr=False)
    """The whole report.json."""


MANIFEST = "manifest.json"
"""The report set's manifest (written last by ``mpcrl run``; see reports/README.md)."""


def check_manifest(folder: "str | os.PathLike[str]") -> bool:
    """Checks a report folder against its manifest with the CLI's reader (``mpcrl report``):
    raises :class:`mpcrl.InputError` naming the manifest or the file when the set is incomplete
    (its write stopped) or a listed file is missing, special or has other bytes. Returns False,
    with a warning, for a folder with no manifest (written before manifests existed)."""
    folder = os.fspath(folder) or "."
    sealed = _core.check_manifest(folder)
    if not sealed:
        warnings.warn(_unsealed(folder))
    return sealed


def _unsealed(folder: str) -> str:
    """The CLI's warning for a folder with no manifest (without its ``warning:`` prefix)."""
    return _core.unsealed_warning(folder).removeprefix("warning: ")


def read_report(path: "str | os.PathLike[str]") -> Report:
    """Reads a report folder (or its report.json) with the CLI's reader, so with its checks:
    the manifest (:func:`check_manifest`), special files (a FIFO, a device) and size limits,
    the schema version, reports/schema.json and unique groups; each error is an
    :class:`mpcrl.InputError` naming the file (``FileNotFoundError`` for a missing one). Gives
    the frames ``episodes``, ``steps`` and ``groups`` from the tidy CSVs, with the settings and
    provenance of report.json both on the result and in every frame's ``attrs``."""
    p = os.fspath(path)
    text, sealed, tables = _core.read_report(p)
    if not sealed:
        folder = os.path.dirname(p) if p.endswith(".json") else p
        warnings.warn(_unsealed(folder))
    report: dict[str, Any] = json.loads(text)
    for name in ("episodes.csv", "groups.csv"):
        if name not in tables:
            folder = os.path.dirname(p) if p.endswith(".json") else p
            raise FileNotFoundError(f"{os.path.join(folder, name)}: No such file or directory")
    frames = {}
    for name, fp in tables.items():
        try:
            frames[name] = pd.read_csv(fp)
        except (ValueError, UnicodeDecodeError) as e:
            raise InputError(f"{fp}: {e}") from None
    episodes = frames["episodes.csv"]
    steps = frames.get("steps.csv")
    groups = frames["groups.csv"]
    settings = report.get("settings", {})
    provenance = report.get("provenance", {})
    for df in (episodes, steps, groups):
        if df is not None:
            df.attrs["settings"] = settings
            df.attrs["provenance"] = provenance
            df.attrs["name"] = report.get("name")
    return Report(
        episodes=episodes,
        steps=steps,
        groups=groups,
        settings=settings,
        provenance=provenance,
        report=report,
    )

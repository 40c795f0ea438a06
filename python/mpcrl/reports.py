"""A run's report as pandas frames."""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from dataclasses import dataclass, field
from typing import Any, Optional

import pandas as pd


@dataclass
class Report:
    """The tidy tables of a report folder (``mpcrl run --out DIR``) and its settings."""

    episodes: pd.DataFrame
    """One row per episode (episodes.csv)."""
    steps: Optional[pd.DataFrame]
    """One row per step (steps.csv; None when the folder keeps none)."""
    groups: pd.DataFrame
    """One row per group (groups.csv)."""
    settings: dict = field(default_factory=dict)
    """report.json's ``settings``."""
    provenance: dict = field(default_factory=dict)
    """report.json's ``provenance`` (the inputs' digests)."""
    report: dict = field(default_factory=dict, repr=False)
    """The whole report.json."""


def _frame(path: str, required: bool) -> Optional[pd.DataFrame]:
    if not os.path.exists(path):
        if required:
            raise FileNotFoundError(f"{path}: No such file or directory")
        return None
    return pd.read_csv(path)


MANIFEST = "manifest.json"
"""The report set's manifest (written last by ``mpcrl run``; see reports/README.md)."""


def _sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 16), b""):
            h.update(block)
    return h.hexdigest()


def check_manifest(folder: str) -> bool:
    """Checks a report folder against its manifest, as ``mpcrl report`` does: raises
    :class:`mpcrl.InputError` naming the manifest or the file when the set is incomplete (its
    write stopped) or a listed file is missing or has other bytes. Returns False, with a
    warning, for a folder with no manifest (written before manifests existed)."""
    from . import InputError

    mp = os.path.join(folder, MANIFEST)
    if not os.path.lexists(mp):
        warnings.warn(f"{folder}: no {MANIFEST}, so its files cannot be checked to come from one run")
        return False
    try:
        with open(mp, encoding="utf-8") as f:
            m = json.load(f)
    except (OSError, ValueError) as e:
        raise InputError(f"{mp}: {e}") from None
    if not isinstance(m, dict) or m.get("format") != "mpcrl-report-set/1":
        raise InputError(f"{mp}: format: not mpcrl-report-set/1")
    if m.get("complete") is not True:
        raise InputError(f"{mp}: the report set is incomplete (its write stopped); run again")
    files = m.get("files")
    if not isinstance(files, dict):
        raise InputError(f"{mp}: files: not a table")
    for name, want in files.items():
        parts = name.split("/")
        if os.path.isabs(name) or any(x in ("", ".", "..") for x in parts):
            raise InputError(f"{mp}: lists {name!r}, which is not a path inside the folder")
        fp = os.path.join(folder, *parts)
        if not os.path.isfile(fp):
            raise InputError(f"{fp}: listed in {MANIFEST} but missing")
        if _sha256(fp) != want:
            raise InputError(f"{fp}: its bytes are not those {MANIFEST} lists")
    return True


def read_report(path: "str | os.PathLike[str]") -> Report:
    """Reads a report folder (or its report.json): the frames ``episodes``, ``steps`` and
    ``groups`` from the tidy CSVs, with the settings and provenance of report.json both on the
    result and in every frame's ``attrs``. The folder is checked against its manifest first
    (:func:`check_manifest`)."""
    p = os.fspath(path)
    folder = os.path.dirname(p) if p.endswith(".json") else p
    rj = os.path.join(folder, "report.json")
    if not os.path.exists(rj):
        raise FileNotFoundError(f"{rj}: No such file or directory")
    check_manifest(folder or ".")
    with open(rj, encoding="utf-8") as f:
        try:
            report: dict[str, Any] = json.load(f)
        except json.JSONDecodeError as e:
            from . import InputError

            raise InputError(f"{rj}: {e}") from None
    episodes = _frame(os.path.join(folder, "episodes.csv"), True)
    steps = _frame(os.path.join(folder, "steps.csv"), False)
    groups = _frame(os.path.join(folder, "groups.csv"), True)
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

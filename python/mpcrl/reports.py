"""A run's report as pandas frames."""

from __future__ import annotations

import json
import os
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


def read_report(path: "str | os.PathLike[str]") -> Report:
    """Reads a report folder (or its report.json): the frames ``episodes``, ``steps`` and
    ``groups`` from the tidy CSVs, with the settings and provenance of report.json both on the
    result and in every frame's ``attrs``."""
    p = os.fspath(path)
    folder = os.path.dirname(p) if p.endswith(".json") else p
    rj = os.path.join(folder, "report.json")
    if not os.path.exists(rj):
        raise FileNotFoundError(f"{rj}: No such file or directory")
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

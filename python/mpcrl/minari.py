"""Minari datasets (Farama's offline-RL format, ``pip install "minari[hdf5]" pillow``) from the
recordings and from a run's episodes, with the spaces of ``mpcrl/TurtleBot3-v0``.

The episodes are the Rust harness's (``mpcrl::dataset::offline``): observations are poses in the
goal frame; actions the logged commands (or the applied actions of a run) as a share of the
profile's box, the environment's normalised actions (a logged command outside the box is clipped
into it and counted); rewards −ρ·δ under the weights; a step is terminated when the pose after it
is within the stabilisation tolerances, and the last step of each episode is truncated. Gaps in
time and samples with no logged command end an episode; nothing is bridged. The dataset's
metadata (``dataset.storage.metadata["mpcrl"]``) names every source file with its sha256.

From the shell: ``python -m mpcrl.minari --id NAMESPACE/NAME-v0 [--run DIR] [PATHS ...]``
(``mpcrl dataset export --to minari`` runs it).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import sys
import warnings
from typing import Any, Optional, Sequence

import numpy as np

from . import _core
from ._core import InputError

#: Minari's dataset id: an optional namespace, a name, a version.
_ID = re.compile(r"^(?:[\w-]+/)*[\w-]+-v\d+$")


def _root() -> str:
    """Where Minari keeps datasets: ``MINARI_DATASETS_PATH``, else ``~/.minari/datasets``."""
    return os.environ.get("MINARI_DATASETS_PATH") or os.path.join(
        os.path.expanduser("~"), ".minari", "datasets"
    )


def export(
    dataset_id: str,
    paths: Optional[Sequence[str]] = None,
    report: Optional[str] = None,
    *,
    goal: Sequence[float] = (0.0, 0.0, 0.0),
    dt: float = 0.1,
    weights: Sequence[float] = (1.0, 10.0, 1.0, 0.0, 0.0),
    profile: str = "paper",
    duration: float = 20.0,
    overwrite: bool = False,
) -> Any:
    """Writes the Minari dataset ``dataset_id`` (``namespace/name-vN``) where Minari looks
    (``MINARI_DATASETS_PATH``) and returns it, loaded. Its episodes come from the recordings
    ``paths``, or from the run folder ``report`` (its ``episodes/*.json``), or, with neither, from
    the embedded dataset. The spaces are those of ``gymnasium.make("mpcrl/TurtleBot3-v0",
    goal=goal, dt=dt, weights=weights, profile=profile, duration=duration)``; an observation
    outside them is refused, naming its episode and step. An existing dataset is refused
    unless ``overwrite``."""
    import minari
    from minari.data_collector import EpisodeBuffer

    from .gym import TurtleBot3Env

    if not isinstance(dataset_id, str) or not _ID.match(dataset_id):
        raise InputError(
            f"dataset id: {dataset_id!r} is not Minari's form namespace/name-v0 (letters, digits, "
            "_ and -, a version)"
        )
    if paths is not None and report is not None:
        raise InputError("export: give recordings or a run, not both")
    env = TurtleBot3Env(
        goal=list(goal), dt=dt, weights=list(weights), profile=profile, duration=duration
    )
    episodes, sources, clipped, skipped = _core.offline_episodes(
        [os.fspath(p) for p in (paths or ["default"])] if report is None else [],
        None if report is None else os.fspath(report),
        float(dt),
        [float(x) for x in goal],
        [float(x) for x in weights],
        str(profile),
    )
    if not episodes:
        raise InputError(
            "export: no episode: the recordings have no logged commands (or no two samples in a row)"
        )
    buffers = []
    space = env.observation_space
    for source, o, a, r, te, tr in episodes:
        obs = np.asarray(o, dtype=np.float64).reshape(-1, 3)
        for k, x in enumerate(obs):
            if not space.contains(x):
                raise InputError(
                    f"{source}: step {k}: the pose {x.tolist()} (goal frame) is outside "
                    f"TurtleBot3-v0's observation space (±{env.reach:.3f} m): export with a "
                    "larger duration or a nearer goal"
                )
        buffers.append(
            EpisodeBuffer(
                observations=obs,
                actions=np.asarray(a, dtype=np.float64).reshape(-1, 2),
                rewards=list(r),
                terminations=list(te),
                truncations=list(tr),
            )
        )
    target = os.path.join(_root(), dataset_id)
    if os.path.exists(target):
        if not overwrite:
            raise InputError(
                f"dataset id: {dataset_id} exists at {target}: pass overwrite=True (--overwrite)"
            )
        minari.delete_dataset(dataset_id)
    kind = "run" if report is not None else "recordings"
    try:
        with warnings.catch_warnings():
            # no evaluation environment or spec: the spaces are given, the dataset is logged data
            warnings.simplefilter("ignore", UserWarning)
            ds = minari.create_dataset_from_buffers(
                dataset_id=dataset_id,
                buffer=buffers,
                env=None,
                observation_space=env.observation_space,
                action_space=env.action_space,
                algorithm_name=(
                    "mpcrl run episodes" if kind == "run" else "logged TurtleBot3 commands"
                ),
                author="mpcrl",
                code_permalink="mpcrl dataset export --to minari",
                description=(
                    f"TurtleBot3 {kind} as mpcrl/TurtleBot3-v0 transitions: poses in the goal "
                    f"frame of {list(goal)}, normalised [v, w] actions (profile {profile}), "
                    f"rewards -rho*dt with weights {list(weights)}, dt {dt} s"
                ),
            )
            ds.storage.update_metadata(
                {
                    "mpcrl": {
                        "kind": kind,
                        "sources": [
                            {"path": p, "sha256": h, "bytes": int(b)} for p, h, b in sources
                        ],
                        "settings": {
                            "goal": [float(x) for x in goal],
                            "dt": float(dt),
                            "weights": [float(x) for x in weights],
                            "profile": str(profile),
                            "duration": float(duration),
                        },
                        "actions_clipped": int(clipped),
                        "samples_skipped": int(skipped),
                    }
                }
            )
    except BaseException:
        # a failed write leaves no half dataset behind
        shutil.rmtree(target, ignore_errors=True)
        raise
    return minari.load_dataset(dataset_id)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``python -m mpcrl.minari``: the export from the shell; prints the dataset's path and
    counts."""
    ap = argparse.ArgumentParser(prog="python -m mpcrl.minari", description=__doc__.split("\n")[0])
    ap.add_argument("--id", required=True, help="the dataset id, namespace/name-v0")
    ap.add_argument("--run", help="a run's folder (its episodes/*.json) instead of recordings")
    ap.add_argument("--dt", type=float, default=0.1)
    ap.add_argument("--goal", default="0,0,0")
    ap.add_argument("--weights", default="1,10,1,0,0")
    ap.add_argument("--profile", default="paper")
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--overwrite", action="store_true")
    ap.add_argument("paths", nargs="*", help="recordings (none: the embedded dataset)")
    a = ap.parse_args(argv)

    def nums(what: str, text: str) -> list[float]:
        try:
            return [float(x) for x in text.split(",")]
        except ValueError:
            raise InputError(f"--{what}: must be numbers separated by commas, got {text!r}") from None

    try:
        ds = export(
            a.id,
            paths=a.paths or None,
            report=a.run,
            goal=nums("goal", a.goal),
            dt=a.dt,
            weights=nums("weights", a.weights),
            profile=a.profile,
            duration=a.duration,
            overwrite=a.overwrite,
        )
    except (InputError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(
        f"{os.path.join(_root(), a.id)}: {ds.total_episodes} episodes, {ds.total_steps} steps"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())

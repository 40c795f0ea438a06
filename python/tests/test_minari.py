"""Minari export, read back with ``minari.load_dataset`` and held to its sources read here: the
embedded recording's CSV (poses, commands, the running cost recomputed), the replay
environment's rewards, a run's episode files (their accumulated costs) and the files' digests.
Without minari the tests skip, except under CI, where they fail."""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
CSV = ROOT / "datasets" / "sim-default" / "states.csv"

try:
    import minari
except ImportError:  # pragma: no cover - CI installs it
    if os.environ.get("CI"):
        raise
    pytest.skip('minari is not installed (pip install "minari[hdf5]" pillow)', allow_module_level=True)

import mpcrl.gym
import mpcrl.minari
from mpcrl import InputError

from cli_binary import cli


@pytest.fixture(autouse=True)
def datasets(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    root = tmp_path / "minari"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root


def test_the_embedded_recording_exports_as_its_csv_says(datasets: Path) -> None:
    ds = mpcrl.minari.export("mpcrl/embedded-v0")
    rows = list(csv.DictReader(open(CSV)))
    t = np.array([float(r["t"]) for r in rows])
    # the embedded recording is at δ = 0.1 s with a command on every row: one episode
    assert np.allclose(np.diff(t), 0.1)
    assert ds.total_episodes == 1 and ds.total_steps == len(rows) - 1
    env = gymnasium.make("mpcrl/TurtleBot3-v0")
    assert ds.observation_space == env.observation_space
    assert ds.action_space == env.action_space
    ep = next(iter(ds.iterate_episodes()))
    x = np.array([[float(r["x"]), float(r["y"]), float(r["yaw"])] for r in rows])
    x[:, 2] = (x[:, 2] + math.pi) % (2 * math.pi) - math.pi
    assert np.allclose(ep.observations, x, atol=1e-9)
    limits = np.array([0.22, 2.48])
    cmd = np.array([[float(r["cmd_v"]), float(r["cmd_omega"])] for r in rows[:-1]])
    a = np.clip(cmd / limits, -1, 1)
    assert np.allclose(ep.actions, a, atol=1e-12)
    rho = x[:-1, 0] ** 2 + 10 * x[:-1, 1] ** 2 + x[:-1, 2] ** 2
    assert np.allclose(ep.rewards, -rho * 0.1, atol=1e-9)
    assert ep.truncations[-1] and not ep.truncations[:-1].any()
    within = (np.hypot(x[1:, 0], x[1:, 1]) <= 0.05) & (np.abs(x[1:, 2]) <= 0.1)
    assert np.array_equal(ep.terminations, within)
    # the replay environment stepped with the logged commands gives the same rewards
    replay = gymnasium.make("mpcrl/TurtleBot3Replay-v0").unwrapped
    replay.reset()
    got = [replay.step(u)[1] for u in a * limits]
    assert np.allclose(got, ep.rewards, atol=1e-12)
    md = ds.storage.metadata["mpcrl"]
    assert md["kind"] == "recordings" and md["actions_clipped"] == 0
    assert md["sources"][0]["sha256"] == hashlib.sha256(CSV.read_bytes()).hexdigest()


def test_a_runs_episodes_export_with_their_costs(tmp_path: Path) -> None:
    exp = tmp_path / "two.toml"
    exp.write_text(
        'name = "two"\ncontrollers = ["mpc", "rql"]\nbackends = ["sqp"]\nhorizons_s = [0.5]\n'
        "pred_step = 0.1\ndt = 0.1\nduration = 4.0\ngoal = [0.0, 0.0, 0.0]\n"
        "starts = [[-1.0, -1.0, 0.0], [1.0, -0.5, 1.0]]\nruns = 1\nseed = 0\n"
        "noise_std = [0.0, 0.0]\nactuator_lag = 0.05\nweights = [1.0, 10.0, 1.0, 0.0, 0.0]\n"
        'gamma = 1.0\nprofile = "paper"\ncritic_buffer = 10\ncritic_features = "quadratic"\n'
        "critic_ridge = 100.0\n"
    )
    out = tmp_path / "run"
    r = subprocess.run(
        [cli(), "run", "--config", str(exp), "--out", str(out)],
        capture_output=True, text=True, timeout=600,
    )
    assert r.returncode == 0, r.stderr
    files = sorted((out / "episodes").glob("*.json"))
    assert len(files) == 4
    ds = mpcrl.minari.export("mpcrl/run-v0", report=str(out))
    assert ds.total_episodes == 4 and ds.total_steps == 4 * 40
    for f, ep in zip(files, ds.iterate_episodes()):
        src = json.loads(f.read_text())["result"]
        assert math.isclose(-float(np.sum(ep.rewards)), src["accumulated_cost"], rel_tol=1e-9)
        assert np.allclose(ep.observations[0], [src["records"][0]["state"]][0])
        assert np.allclose(ep.observations[-1], src["final_state"])
    md = ds.storage.metadata["mpcrl"]
    assert [s["sha256"] for s in md["sources"]] == [
        hashlib.sha256(f.read_bytes()).hexdigest() for f in files
    ]


def test_the_shell_export_and_its_refusals(datasets: Path) -> None:
    r = subprocess.run(
        [cli(), "dataset", "export", "--to", "minari", "--id", "mpcrl/shell-v0",
         "--python", sys.executable],
        capture_output=True, text=True, timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert minari.load_dataset("mpcrl/shell-v0").total_episodes == 1
    again = subprocess.run(
        [cli(), "dataset", "export", "--to", "minari", "--id", "mpcrl/shell-v0",
         "--python", sys.executable],
        capture_output=True, text=True, timeout=300,
    )
    assert again.returncode != 0 and "exists" in again.stderr
    with pytest.raises(InputError, match="Minari's form"):
        mpcrl.minari.export("no version")
    # the recording 20 m off: beyond the default environment's observation bound (8.2 m)
    rows = list(csv.DictReader(open(CSV)))
    far = datasets.parent / "far.csv"
    with open(far, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({**r, "x": f"{float(r['x']) + 20.0:.6f}"})
    with pytest.raises(InputError, match="outside"):
        mpcrl.minari.export("mpcrl/far-v0", paths=[str(far)])
    # a refused export leaves nothing behind
    assert not (datasets / "mpcrl" / "far-v0").exists()
    with pytest.raises(FileNotFoundError):
        mpcrl.minari.export("mpcrl/missing-v0", paths=["/nonexistent/rec.csv"])


def test_gaps_split_episodes(tmp_path: Path) -> None:
    rows = list(csv.DictReader(open(CSV)))
    rec = tmp_path / "gap.csv"
    with open(rec, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        for i, r in enumerate(rows[:60]):
            r = dict(r)
            if i >= 30:  # a 2 s gap after row 29
                r["t"] = f"{float(r['t']) + 2.0:.6f}"
            if i == 45:  # and no command at row 45
                r["cmd_v"] = r["cmd_omega"] = ""
            w.writerow(r)
    ds: Any = mpcrl.minari.export("mpcrl/gap-v0", paths=[str(rec)])
    lengths = [len(e.rewards) for e in ds.iterate_episodes()]
    # rows 0..29 (29 steps), 30..45 (15 steps, the last command at 44), 46..59 (13 steps)
    assert lengths == [29, 15, 13], lengths

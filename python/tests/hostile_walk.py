"""Walks every public entry point of the Python package with hostile arguments; run in a
subprocess by test_hostile.py, so that an abort (a signal) or a hang fails that test instead of
taking pytest with it.

Prints one JSON line per call: {"call", "outcome": "raised" | "returned" | "panic", "type",
"message"}. A call that raises a BaseException that is no Exception (pyo3's PanicException, a
SystemExit) is reported as "panic" and the walk goes on. Argument: a scratch folder.
"""

from __future__ import annotations

import json
import os
import sys
import threading
import warnings
from pathlib import Path

import gymnasium
import numpy as np

import mpcrl
import mpcrl.gym

ROOT = Path(__file__).resolve().parents[2]
PROBLEM = ROOT / "examples" / "problems" / "mpc_n12.json"
NAN = float("nan")
SCRATCH = Path(sys.argv[1])


def record(name: str, f) -> None:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            f()
        out = {"call": name, "outcome": "returned", "type": "", "message": ""}
    except Exception as e:  # noqa: BLE001 - what a user's `except Exception` catches
        out = {"call": name, "outcome": "raised", "type": type(e).__name__, "message": str(e)}
    except BaseException as e:  # noqa: BLE001 - a PanicException is no Exception
        out = {"call": name, "outcome": "panic", "type": type(e).__name__, "message": str(e)}
    print(json.dumps(out), flush=True)


def deep(n: int) -> str:
    return "[" * n + "]" * n


FORM = json.loads(PROBLEM.read_text())

# -- solve: sizes, numbers, forms
record("solve repeat 4e9", lambda: mpcrl.solve(PROBLEM, repeat=4_000_000_000))
record("solve repeat 2**70", lambda: mpcrl.solve(PROBLEM, repeat=2**70))
record("solve repeat 0", lambda: mpcrl.solve(PROBLEM, repeat=0))
record("solve repeat True", lambda: mpcrl.solve(PROBLEM, repeat=True))
record("solve core repeat 4e9", lambda: mpcrl._core.solve("sqp", 1e-6, 4_000_000_000, path=str(PROBLEM)))
record("solve tol nan", lambda: mpcrl.solve(PROBLEM, tol=NAN))
record("solve tol 1e300", lambda: mpcrl.solve(PROBLEM, tol=1e300))
record("solve warm_start 10**6", lambda: mpcrl.solve(PROBLEM, warm_start=[0.0] * 10**6))
record("solve warm_start nan", lambda: mpcrl.solve(PROBLEM, warm_start=[NAN] * 24))
record("solve warm_start text", lambda: mpcrl.solve(PROBLEM, warm_start="abc"))
record("solve dict nested nan", lambda: mpcrl.solve({**FORM, "state": [0.0, NAN, 0.0]}))
record("solve dict horizon 1e9", lambda: mpcrl.solve({**FORM, "horizon_steps": 10**9}))
record("solve int", lambda: mpcrl.solve(5))
record("solve backend", lambda: mpcrl.solve(PROBLEM, backend="\x00" * 10**5))
record("solve core both", lambda: mpcrl._core.solve("sqp", 1e-6, 1, path=str(PROBLEM), text="{}"))
record("solve core deep", lambda: mpcrl._core.solve("sqp", 1e-6, 1, text=deep(100_000)))
record("solve fifo", lambda: mpcrl.solve(SCRATCH / "fifo"))
record("solve dev zero", lambda: mpcrl.solve("/dev/zero"))

# -- Controller: settings, observations, threads
for name, settings in [
    ("horizon 1e9", {"horizon_steps": 10**9}),
    ("buffer 1e12", {"critic_buffer": 10**12}),
    ("weights nan", {"weights": [1.0, NAN, 1.0, 0.0, 0.0]}),
    ("start text", {"start": "x"}),
    ("duration 1e300", {"duration": 1e300}),
    ("seed 2**70", {"seed": 2**70}),
    ("nested", {"weights": [[1.0]] * 5}),
]:
    record(f"Controller {name}", lambda s=settings: mpcrl.Controller("rql", **{"horizon_steps": 4, **s}))
ctl = mpcrl.Controller("rql", horizon_steps=4)
record("act nan", lambda: ctl.act([NAN, 0.0, 0.0]))
record("act text", lambda: ctl.act("abc"))
record("act 10**6", lambda: ctl.act([0.0] * 10**6))
record("act 1e308", lambda: ctl.act([1e308, -1e308, 0.0]))
record("core act wrong type", lambda: ctl._core.act(None))


def in_thread():
    err = []

    def run():
        try:
            ctl.act([-1.0, 0.5, 0.1])
        except BaseException as e:  # noqa: BLE001
            err.append(e)

    t = threading.Thread(target=run)
    t.start()
    t.join(120)
    if err:
        raise err[0]


record("act from another thread", in_thread)

# -- environments
E = "mpcrl/TurtleBot3-v0"
for name, settings in [
    ("dt -1", {"dt": -1.0}),
    ("weights negative", {"weights": [1.0, -1.0, 1.0, 0.0, 0.0]}),
    ("goal nan", {"goal": [0.0, NAN, 0.0]}),
    ("start 1e308", {"start": [1e308, 1e308, 0.0]}),
    ("noise -1", {"noise_std": [-1.0, 0.0]}),
]:
    record(f"make {name}", lambda s=settings: gymnasium.make(E, **s))
env = gymnasium.make(E)
record("reset options text", lambda: env.reset(options="x"))
record("reset options goal nan", lambda: env.reset(options={"goal": [NAN, 0.0, 0.0]}))
record("reset options goal far", lambda: env.reset(options={"goal": [50.0, 50.0, 0.0]}))
record("reset options start 4", lambda: env.reset(options={"start": [0.0] * 4}))
record("reset options unknown", lambda: env.reset(options={"speed": 1}))
env.reset(seed=0)
record("step nan", lambda: env.step([NAN, 0.0]))
record("step text", lambda: env.step("ab"))
record("step 3", lambda: env.step([0.0, 0.0, 0.0]))
record("step 1e308", lambda: env.step([1e308, 0.0]))


def past_truncation():
    e = gymnasium.make(E, duration=0.2).unwrapped
    e.reset(seed=0)
    e.step([0.0, 0.0])
    e.step([0.0, 0.0])
    e.step([0.0, 0.0])


record("step past truncation", past_truncation)


def after_close():
    e = gymnasium.make(E).unwrapped
    e.reset(seed=0)
    e.close()
    e.step([0.0, 0.0])


record("step after close", after_close)
R = "mpcrl/TurtleBot3Replay-v0"
for name, kw in [
    ("weights negative", {"weights": (1.0, -1.0, 1.0, 0.0, 0.0)}),
    ("weights nan", {"weights": (1.0, NAN, 1.0, 0.0, 0.0)}),
    ("weights two", {"weights": (1.0, 1.0)}),
    ("goal nan", {"goal": (NAN, 0.0, 0.0)}),
    ("goal text", {"goal": "abc"}),
    ("dt 1e-300", {"dt": 1e-300}),
    ("dt nan", {"dt": NAN}),
    ("profile", {"profile": "tank"}),
    ("dataset missing", {"dataset": str(SCRATCH / "none.csv")}),
    ("dataset fifo", {"dataset": str(SCRATCH / "fifo")}),
    ("dataset dev zero", {"dataset": "/dev/zero"}),
]:
    record(f"replay {name}", lambda k=kw: gymnasium.make(R, **k))


def replay_past_end():
    e = gymnasium.make(R).unwrapped
    e.reset()
    for _ in range(len(e.poses) + 1):
        e.step([0.0, 0.0])


record("replay past end", replay_past_end)
record("replay step before reset", lambda: gymnasium.make(R).unwrapped.step([0.0, 0.0]))

# -- reports
ref = ROOT / "reports" / "reference"


def folder(name: str, report: bytes | None, fifo: str | None = None) -> Path:
    d = SCRATCH / name
    d.mkdir()
    for f in ("episodes.csv", "groups.csv"):
        (d / f).write_bytes((ref / f).read_bytes())
    if report is not None:
        (d / "report.json").write_bytes(report)
    if fifo:
        if (d / fifo).exists():
            (d / fifo).unlink()
        os.mkfifo(d / fifo)
    return d


good = json.loads((ref / "report.json").read_text())
for name, report, fifo in [
    ("fifo report", None, "report.json"),
    ("fifo manifest", (ref / "report.json").read_bytes(), "manifest.json"),
    ("fifo episodes", (ref / "report.json").read_bytes(), "episodes.csv"),
    ("deep", deep(100_000).encode(), None),
    ("list", b"[1, 2]", None),
    ("non-utf8", b"\xff\xfe{" * 100, None),
    ("version 1", json.dumps({**good, "schema_version": 1}).encode(), None),
    ("version 999", json.dumps({**good, "schema_version": 999}).encode(), None),
    ("version none", json.dumps({k: v for k, v in good.items() if k != "schema_version"}).encode(), None),
    ("rate 7.5", json.dumps({**good, "groups": [{**good["groups"][0], "success_rate": 7.5}]}).encode(), None),
    ("dup group", json.dumps({**good, "groups": [good["groups"][0]] * 2}).encode(), None),
]:
    d = folder(name.replace(" ", "-"), report, fifo)
    record(f"read_report {name}", lambda d=d: mpcrl.read_report(d))
record("check_manifest fifo", lambda: mpcrl.reports.check_manifest(SCRATCH / "fifo-manifest"))
record("read_report int", lambda: mpcrl.read_report(5))

# -- settings
record("episode_settings nan in list", lambda: mpcrl.episode_settings(start=[0.0, NAN, 0.0]))
record("episode_settings object", lambda: mpcrl.episode_settings(start=object()))
print(json.dumps({"call": "end", "outcome": "end", "type": "", "message": ""}), flush=True)

"""The TurtleBot3 stand-in (`scripts/turtlebot3_standin.py`) on Cyclone DDS over loopback unicast:
commands sent here as ROS 2 `Twist` on `rt/cmd_vel` move it as a unicycle with its delay and lag, its
`/odom` arrives at 30 Hz with the yaw in the quaternion, a zero command stops it, and a `Twist`
writer does not reach a `TwistStamped` stand-in (different DDS types never match). Skips without
`cyclonedds`, fails under CI. Every wait is bounded."""
import importlib.util
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "turtlebot3_standin.py"


def standin_module():
    spec = importlib.util.spec_from_file_location("turtlebot3_standin", SCRIPT)
    m = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(m)
    return m


@pytest.fixture(scope="module")
def dds():
    try:
        import cyclonedds  # noqa: F401
    except ImportError:
        if os.environ.get("CI"):
            pytest.fail("CI must have cyclonedds in the test environment")
        pytest.skip("cyclonedds is not installed: pip install cyclonedds")
    m = standin_module()
    os.environ["CYCLONEDDS_URI"] = m.LOOPBACK_URI  # loopback unicast only, whatever the caller set
    return m


def run_standin(domain, log, *args):
    env = dict(os.environ, ROS_LOCALHOST_ONLY="1", ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    return subprocess.Popen(
        [sys.executable, str(SCRIPT), "--domain", str(domain), "--log", str(log), *args],
        env=env,
        stderr=subprocess.PIPE,
        text=True,
    )


def read_log(path):
    return [json.loads(line) for line in Path(path).read_text().splitlines()]


def test_commands_move_the_standin_as_a_unicycle_and_zero_stops_it(dds, tmp_path):
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.pub import DataWriter
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic

    domain = 40 + os.getpid() % 50
    log = tmp_path / "standin.jsonl"
    p = run_standin(domain, log, "--start", "0,0,0", "--delay", "0.05", "--lag", "0.1", "--duration", "8")
    try:
        m = dds.ros_types()
        dp = DomainParticipant(domain)
        w = DataWriter(dp, Topic(dp, "rt/cmd_vel", m.Twist), qos=dds.qos_default())
        r = DataReader(dp, Topic(dp, "rt/odom", m.Odometry), qos=dds.qos_default())
        deadline = time.monotonic() + 5.0
        while not r.take(N=10):  # the stand-in is up once its odometry arrives
            assert time.monotonic() < deadline, "no odometry from the stand-in within 5 s"
            time.sleep(0.02)
        # 2 s of v = 0.2 m/s, ω = 0.5 rad/s at 10 Hz, then zero
        t0 = time.monotonic()
        while time.monotonic() - t0 < 2.0:
            w.write(m.Twist(linear=m.Vector3(x=0.2), angular=m.Vector3(z=0.5)))
            time.sleep(0.1)
        w.write(m.Twist())
        time.sleep(1.0)  # delay + 10 lag constants: stopped
        odom = []
        t1 = time.monotonic()
        while time.monotonic() - t1 < 1.0:
            odom += r.take(N=100)
            time.sleep(0.02)
    finally:
        p.terminate()
        p.wait(timeout=10)
    assert odom, "no odometry in the last second"
    # 30 Hz, within scheduling jitter
    assert 20 <= len(odom) <= 40, f"{len(odom)} odometry messages in 1 s (30 Hz expected)"
    last = odom[-1]
    q = last.pose.pose.orientation
    yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
    # the arc of radius v/ω = 0.4 m from the origin: after the delay and the lag the robot drove
    # for about 2 s at 0.2 m/s, so it turned about 1 rad and its distance from the start is the
    # chord 2·0.4·sin(θ/2); the tolerances cover the 10 Hz command edges and the first-order lag
    assert abs(yaw - 1.0) < 0.15, f"yaw {yaw:.3f} rad after 2 s at 0.5 rad/s"
    chord = math.hypot(last.pose.pose.position.x, last.pose.pose.position.y)
    assert abs(chord - 0.8 * math.sin(yaw / 2)) < 0.02, f"distance {chord:.3f} m off the arc of yaw {yaw:.3f}"
    assert abs(last.twist.twist.linear.x) < 1e-3 and abs(last.twist.twist.angular.z) < 1e-3, "not stopped"
    summary = read_log(log)[-1]
    assert summary["kind"] == "summary" and summary["stopped"] == "SIGTERM"
    assert summary["commands"] >= 15, summary


def test_a_twist_does_not_reach_a_twist_stamped_standin(dds, tmp_path):
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.pub import DataWriter
    from cyclonedds.topic import Topic

    domain = 100 + os.getpid() % 50
    log = tmp_path / "standin.jsonl"
    p = run_standin(domain, log, "--cmd-type", "twist-stamped", "--duration", "8")
    try:
        m = dds.ros_types()
        dp = DomainParticipant(domain)
        plain = DataWriter(dp, Topic(dp, "rt/cmd_vel", m.Twist), qos=dds.qos_default())
        for _ in range(20):
            plain.write(m.Twist(linear=m.Vector3(x=0.2)))
            time.sleep(0.1)
        # the same topic name with the stamped type (another participant: one topic name, one
        # type per participant) does arrive: the stand-in is listening, the plain Twist was the
        # mismatch
        dp2 = DomainParticipant(domain)
        stamped = DataWriter(dp2, Topic(dp2, "rt/cmd_vel", m.TwistStamped), qos=dds.qos_default())
        for _ in range(20):
            stamped.write(m.TwistStamped(twist=m.Twist(linear=m.Vector3(x=0.1))))
            time.sleep(0.1)
    finally:
        p.terminate()
        p.wait(timeout=10)
    cmds = [e for e in read_log(log) if e["kind"] == "cmd"]
    assert cmds, "the stamped commands did not arrive either"
    assert all(abs(e["v"] - 0.1) < 1e-12 for e in cmds), "a plain Twist reached the TwistStamped reader"

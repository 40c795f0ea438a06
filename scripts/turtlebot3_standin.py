#!/usr/bin/env python3
"""A TurtleBot3 stand-in on Eclipse Cyclone DDS (PyPI `cyclonedds`), written apart from mpcrl's Rust code.

It speaks ROS 2 on DDS without a ROS installation: it reads `geometry_msgs/Twist` (or `TwistStamped`,
`--cmd-type twist-stamped`, as TurtleBot3 on Jazzy) on `/cmd_vel` (DDS topic `rt/cmd_vel`), integrates a
unicycle x' = v cos θ, y' = v sin θ, θ' = ω at 100 Hz with a command delay, a first-order actuator lag
and a gain, and publishes `nav_msgs/Odometry` on `/odom` at 30 Hz (frame `odom`, child `base_footprint`,
yaw in the quaternion, the header stamped with the system clock as ROS does).

QoS as the TurtleBot3 node's defaults: odometry reliable, keep last 10; the command reader reliable, keep
last 10. The domain is `ROS_DOMAIN_ID` (default 0) or `--domain`.

Loopback only: `--loopback` (the default when `ROS_LOCALHOST_ONLY=1` or
`ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`) sets, unless `CYCLONEDDS_URI` is set, a configuration with
multicast off, the interface 127.0.0.1 and the one unicast peer 127.0.0.1.

Every run is bounded: `--duration` seconds (default 120). `--silent-after S` stops publishing odometry
after S seconds (the watchdog test); `--log FILE` writes one JSON line per command received (receive
time since the start and on the system clock, v, ω) and one per odometry sample published, then a summary line at exit.

Usage: scripts/turtlebot3_standin.py [--start X,Y,THETA] [--cmd-type twist|twist-stamped]
       [--delay S] [--lag S] [--gain G] [--duration S] [--silent-after S] [--log FILE] [--loopback]
"""
import argparse
import json
import math
import os
import signal
import sys
import time
from dataclasses import dataclass, field

LOOPBACK_URI = (
    "<CycloneDDS><Domain Id='any'><General><Interfaces>"
    "<NetworkInterface address='127.0.0.1'/></Interfaces>"
    "<AllowMulticast>false</AllowMulticast></General>"
    "<Discovery><ParticipantIndex>auto</ParticipantIndex>"
    "<MaxAutoParticipantIndex>30</MaxAutoParticipantIndex>"
    "<Peers><Peer address='127.0.0.1'/></Peers></Discovery></Domain></CycloneDDS>"
)


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--start", default="-2,-2,0", help="x,y,theta of the robot at t = 0 (m, m, rad)")
    p.add_argument("--cmd-type", choices=["twist", "twist-stamped"], default="twist")
    p.add_argument("--cmd-topic", default="/cmd_vel")
    p.add_argument("--odom-topic", default="/odom")
    p.add_argument("--domain", type=int, default=None, help="DDS domain (default: ROS_DOMAIN_ID or 0)")
    p.add_argument("--delay", type=float, default=0.0, help="command delay [s]")
    p.add_argument("--lag", type=float, default=0.0, help="first-order actuator time constant [s]")
    p.add_argument("--gain", type=float, default=1.0, help="actuator gain on v and ω")
    p.add_argument("--rate", type=float, default=100.0, help="integration rate [Hz]")
    p.add_argument("--odom-rate", type=float, default=30.0, help="odometry rate [Hz]")
    p.add_argument("--duration", type=float, default=120.0, help="stop after this many seconds")
    p.add_argument("--silent-after", type=float, default=None, help="stop publishing odometry after S s")
    p.add_argument("--log", default=None, help="JSON lines of commands received and odometry sent")
    p.add_argument("--loopback", action="store_true", help="loopback unicast only (see the docstring)")
    # `--start -2,-2,0`: a value that starts with a minus sign is still the option's value
    argv = list(argv)
    for i, s in enumerate(argv[:-1]):
        if s == "--start":
            argv[i : i + 2] = [f"--start={argv[i + 1]}"]
            break
    a = p.parse_args(argv)
    try:
        a.start = [float(s) for s in a.start.split(",")]
        if len(a.start) != 3 or not all(math.isfinite(s) for s in a.start):
            raise ValueError
    except ValueError:
        p.error(f"--start: expected three finite numbers x,y,theta, got {a.start!r}")
    for name in ("delay", "lag", "duration"):
        if not (getattr(a, name) >= 0.0 and math.isfinite(getattr(a, name))):
            p.error(f"--{name.replace('_', '-')}: expected a finite number ≥ 0")
    if not (a.rate > 0 and a.odom_rate > 0 and math.isfinite(a.gain)):
        p.error("--rate and --odom-rate must be > 0 and --gain finite")
    return a


def ros_name(topic):
    """The DDS topic of a ROS 2 topic: `/cmd_vel` → `rt/cmd_vel`."""
    return "rt/" + topic.lstrip("/")


def ros_types():
    """The ROS 2 messages this node speaks, as Cyclone DDS IDL structs with ROS 2's DDS type names
    (`geometry_msgs::msg::dds_::Twist_` …). Import after `CYCLONEDDS_URI` is set."""
    from types import SimpleNamespace

    from cyclonedds.idl import IdlStruct
    from cyclonedds.idl.types import array, float64, int32, uint32

    @dataclass
    class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
        sec: int32 = 0
        nanosec: uint32 = 0

    @dataclass
    class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
        stamp: Time = field(default_factory=Time)
        frame_id: str = ""

    @dataclass
    class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
        x: float64 = 0.0
        y: float64 = 0.0
        z: float64 = 0.0

    @dataclass
    class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
        x: float64 = 0.0
        y: float64 = 0.0
        z: float64 = 0.0

    @dataclass
    class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
        x: float64 = 0.0
        y: float64 = 0.0
        z: float64 = 0.0
        w: float64 = 1.0

    @dataclass
    class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
        position: Point = field(default_factory=Point)
        orientation: Quaternion = field(default_factory=Quaternion)

    @dataclass
    class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
        pose: Pose = field(default_factory=Pose)
        covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)

    @dataclass
    class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
        linear: Vector3 = field(default_factory=Vector3)
        angular: Vector3 = field(default_factory=Vector3)

    @dataclass
    class TwistWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
        twist: Twist = field(default_factory=Twist)
        covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)

    @dataclass
    class TwistStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TwistStamped_"):
        header: Header = field(default_factory=Header)
        twist: Twist = field(default_factory=Twist)

    @dataclass
    class Odometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
        header: Header = field(default_factory=Header)
        child_frame_id: str = ""
        pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)
        twist: TwistWithCovariance = field(default_factory=TwistWithCovariance)

    return SimpleNamespace(
        Time=Time,
        Header=Header,
        Vector3=Vector3,
        Point=Point,
        Quaternion=Quaternion,
        Pose=Pose,
        PoseWithCovariance=PoseWithCovariance,
        Twist=Twist,
        TwistWithCovariance=TwistWithCovariance,
        TwistStamped=TwistStamped,
        Odometry=Odometry,
    )


def qos_default():
    """Reliable, keep last 10, volatile: the TurtleBot3 node's QoS for /odom and /cmd_vel."""
    from cyclonedds.core import Policy, Qos
    from cyclonedds.util import duration

    return Qos(
        Policy.Reliability.Reliable(duration(milliseconds=100)),
        Policy.History.KeepLast(10),
        Policy.Durability.Volatile,
    )


def main(argv):
    a = parse_args(argv)
    local = os.environ.get("ROS_LOCALHOST_ONLY") == "1" or (
        os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "").upper() == "LOCALHOST"
    )
    if (a.loopback or local) and not os.environ.get("CYCLONEDDS_URI"):
        os.environ["CYCLONEDDS_URI"] = LOOPBACK_URI
    domain = a.domain if a.domain is not None else int(os.environ.get("ROS_DOMAIN_ID", "0"))

    # imported after CYCLONEDDS_URI is set: the library reads it when the first participant is made
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.pub import DataWriter
    from cyclonedds.sub import DataReader
    from cyclonedds.internal import InvalidSample
    from cyclonedds.topic import Topic

    m = ros_types()
    Time, Header, Vector3, Point, Quaternion = m.Time, m.Header, m.Vector3, m.Point, m.Quaternion
    Pose, PoseWithCovariance, Twist = m.Pose, m.PoseWithCovariance, m.Twist
    TwistWithCovariance, TwistStamped, Odometry = m.TwistWithCovariance, m.TwistStamped, m.Odometry
    qos = qos_default()
    dp = DomainParticipant(domain)
    cmd_type = TwistStamped if a.cmd_type == "twist-stamped" else Twist
    cmd_reader = DataReader(dp, Topic(dp, ros_name(a.cmd_topic), cmd_type), qos=qos)
    odom_writer = DataWriter(dp, Topic(dp, ros_name(a.odom_topic), Odometry), qos=qos)

    log = open(a.log, "w", buffering=1) if a.log else None
    stop = {"why": None}

    def on_signal(signum, _frame):
        stop["why"] = signal.Signals(signum).name

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)

    x, y, th = a.start
    v_act, w_act = 0.0, 0.0  # the actuator's state (after the lag)
    queue = []  # (apply at, v, ω): commands waiting out the delay
    v_cmd, w_cmd = 0.0, 0.0
    t0 = time.monotonic()
    dt = 1.0 / a.rate
    next_tick = t0
    sim_t = 0.0  # the robot's time integrated so far [s since t0]
    next_odom = t0
    received = 0
    published = 0
    while stop["why"] is None:
        now = time.monotonic()
        if now - t0 > a.duration:
            stop["why"] = "duration"
            break
        for s in cmd_reader.take(N=100):
            if isinstance(s, InvalidSample):
                continue  # a writer that went away (disposed or unregistered): no command
            tw = s.twist if a.cmd_type == "twist-stamped" else s
            v, w = float(tw.linear.x), float(tw.angular.z)
            if not (math.isfinite(v) and math.isfinite(w)):
                print(f"stand-in: ignored a non-finite command v={v} ω={w}", file=sys.stderr)
                continue
            received += 1
            queue.append((now + a.delay, v, w))
            if log:
                log.write(
                    json.dumps({"kind": "cmd", "t": now - t0, "wall": time.time(), "v": v, "w": w})
                    + "\n"
                )
        while queue and queue[0][0] <= now:
            _, v_cmd, w_cmd = queue.pop(0)
        # first-order lag toward the commanded speeds, then the unicycle, Euler in steps of the
        # fixed rate up to the wall clock (a late loop catches up rather than slowing the robot's
        # time; past 0.5 s behind, the backlog is dropped)
        steps = 0
        while sim_t + dt <= now - t0 and steps < 50:
            k = 1.0 if a.lag == 0.0 else 1.0 - math.exp(-dt / a.lag)
            v_act += k * (a.gain * v_cmd - v_act)
            w_act += k * (a.gain * w_cmd - w_act)
            x += dt * v_act * math.cos(th)
            y += dt * v_act * math.sin(th)
            th = math.atan2(math.sin(th + dt * w_act), math.cos(th + dt * w_act))
            sim_t += dt
            steps += 1
        if now - t0 - sim_t > 0.5:
            sim_t = now - t0
        if now >= next_odom and (a.silent_after is None or now - t0 < a.silent_after):
            next_odom += 1.0 / a.odom_rate
            wall = time.time()
            msg = Odometry(
                header=Header(
                    stamp=Time(sec=int(wall), nanosec=int((wall % 1.0) * 1e9)), frame_id="odom"
                ),
                child_frame_id="base_footprint",
                pose=PoseWithCovariance(
                    pose=Pose(
                        position=Point(x=x, y=y, z=0.0),
                        orientation=Quaternion(z=math.sin(th / 2), w=math.cos(th / 2)),
                    )
                ),
                twist=TwistWithCovariance(
                    twist=Twist(linear=Vector3(x=v_act), angular=Vector3(z=w_act))
                ),
            )
            odom_writer.write(msg)
            published += 1
            if log:
                log.write(
                    json.dumps({"kind": "odom", "t": now - t0, "x": x, "y": y, "theta": th}) + "\n"
                )
        next_tick += dt
        time.sleep(max(0.0, next_tick - time.monotonic()))
    summary = {
        "kind": "summary",
        "stopped": stop["why"],
        "commands": received,
        "odometry": published,
        "final": [x, y, th],
    }
    if log:
        log.write(json.dumps(summary) + "\n")
        log.close()
    print(json.dumps(summary), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

"""``agv-nav bench e2e --ros2``: what the ROS 2 gateway costs on the odometry path.

A router and ``agv-nav ros2`` run as processes; this process publishes fake agv-nav odometry
(``stamp_ns`` = wall clock at publishing) and listens both to ``agv/<robot>/odom`` (the
direct path) and, as a ROS 2 node would, to ``/<robot>/odom`` on the rmw_zenoh key. Latency is
arrival minus the odometry's stamp; the gateway's share is the ROS 2 median minus the direct
median (one more hop through the router, the decode, the CDR and the attachment).

1. latency: one robot at ``--ros2-rate`` Hz for ``--ros2-samples`` samples;
2. load: ``--ros2-robots`` robots at 10 Hz each for ``--ros2-seconds``: samples out, in.

Numbers are printed, never asserted (the machine is shared).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

__all__ = ["add_ros2_arguments", "main_ros2"]


def add_ros2_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("--ros2")
    g.add_argument("--ros2", action="store_true", help="measure the ROS 2 gateway instead (see docs/ros2.md)")
    g.add_argument("--ros2-samples", type=int, default=500, help="latency samples (default 500)")
    g.add_argument("--ros2-rate", type=float, default=50.0, help="latency phase rate [Hz] (default 50)")
    g.add_argument("--ros2-robots", type=int, default=10, help="robots of the load phase (default 10)")
    g.add_argument("--ros2-seconds", type=float, default=10.0, help="load phase length [s] (default 10)")


def _pct(xs: list[float], q: float) -> float:
    if not xs:
        return float("nan")
    s = sorted(xs)
    return s[min(len(s) - 1, int(q * len(s)))]


class _Probe:
    """Arrival-minus-stamp latencies [ms] of odometry, per robot, on one path."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.lat: list[float] = []
        self.count: dict[str, int] = {}
        self.on = False

    def add(self, robot: str, stamp_ns: int, now_ns: int) -> None:
        with self.lock:
            if self.on:
                self.lat.append((now_ns - stamp_ns) / 1e6)
                self.count[robot] = self.count.get(robot, 0) + 1

    def reset(self, on: bool) -> None:
        with self.lock:
            self.lat, self.count, self.on = [], {}, on


def _publish(
    pubs: dict[str, Any], robots: list[str], rate_per_robot: float, seconds: float, n: int | None
) -> int:
    """Publish odometry round-robin, each robot at ``rate_per_robot``; returns samples sent."""
    from messages import Odometry

    period = 1.0 / (rate_per_robot * len(robots))
    sent, k = 0, 0
    t0 = time.perf_counter()
    end = t0 + seconds
    while (n is None and time.perf_counter() < end) or (n is not None and sent < n):
        robot = robots[k % len(robots)]
        pubs[robot].put(Odometry(stamp_ns=time.time_ns(), robot_id=robot, x=1.0 + 0.001 * k, y=2.0, theta=0.1,
                                 v=0.5, w=0.0, step=k))  # fmt: skip
        sent += 1
        k += 1
        delay = t0 + k * period - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
    return sent


def run_ros2(args: argparse.Namespace) -> dict[str, Any]:
    import msgspec

    from messages import Odometry
    from messages.keys import Keys
    from services.common.health import HealthMonitor
    from services.common.pubsub import LATEST, declare_publisher
    from services.demo import Stack, client_session
    from services.ros2_gateway import mapping as mp

    keys = Keys()
    wire = mp.Wire()
    odom_type = mp.ROS_TYPES["odom"]
    robots_all = [f"agv{i + 1}" for i in range(max(1, args.ros2_robots))]
    direct, ros = _Probe(), _Probe()
    dec = msgspec.msgpack.Decoder(Odometry)
    res: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="agv-nav-bench-ros2-") as tmp, Stack(Path(tmp)) as stack:
        endpoint = stack.start_router()
        stack.start("ros2", "ros2")
        pub_s, sub_s = client_session(endpoint), client_session(endpoint)
        subs: list[Any] = []
        try:
            health = HealthMonitor(sub_s, keys)
            if not health.wait_for(["ros2_gateway"], timeout=90.0):
                raise SystemExit("agv-nav bench e2e --ros2: the gateway did not come up")
            health.undeclare()

            def on_direct(sample: Any) -> None:
                now = time.time_ns()
                m = dec.decode(sample.payload.to_bytes())
                direct.add(m.robot_id, m.stamp_ns, now)

            def on_ros(sample: Any) -> None:
                now = time.time_ns()
                topic, _, _ = wire.split_key(str(sample.key_expr))
                mp.decode_attachment(sample.attachment.to_bytes())
                m = mp.deserialize(sample.payload.to_bytes(), odom_type)
                stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
                ros.add(topic.strip("/").split("/")[0], stamp, now)

            subs.append(sub_s.declare_subscriber(keys.odom("*"), on_direct))
            subs.append(sub_s.declare_subscriber(wire.topic_key("/*/odom", odom_type), on_ros))
            pubs = {r: declare_publisher(pub_s, keys.odom(r), Odometry, LATEST) for r in robots_all}
            # warm-up: every robot once, so that the gateway has declared its ROS 2 publishers
            _publish(pubs, robots_all, 10.0, 0.0, len(robots_all) * 3)
            time.sleep(1.5)

            direct.reset(True)
            ros.reset(True)
            sent = _publish(pubs, robots_all[:1], args.ros2_rate, 0.0, args.ros2_samples)
            time.sleep(1.5)
            with direct.lock, ros.lock:
                d, r = list(direct.lat), list(ros.lat)
            res["latency"] = {
                "sent": sent, "direct_received": len(d), "ros_received": len(r),
                "direct_median_ms": statistics.median(d) if d else None, "direct_p99_ms": _pct(d, 0.99),
                "ros_median_ms": statistics.median(r) if r else None, "ros_p99_ms": _pct(r, 0.99),
            }  # fmt: skip

            direct.reset(True)
            ros.reset(True)
            sent = _publish(pubs, robots_all, 10.0, args.ros2_seconds, None)
            time.sleep(1.5)
            with direct.lock, ros.lock:
                d, r, per = list(direct.lat), list(ros.lat), dict(ros.count)
            res["load"] = {
                "robots": len(robots_all), "rate_hz": 10.0, "seconds": args.ros2_seconds, "sent": sent,
                "direct_received": len(d), "ros_received": len(r), "ros_per_robot": per,
                "ros_median_ms": statistics.median(r) if r else None, "ros_p99_ms": _pct(r, 0.99),
                "direct_median_ms": statistics.median(d) if d else None,
            }  # fmt: skip
        finally:
            for s in subs:
                s.undeclare()
            pub_s.close()
            sub_s.close()
    return res


def main_ros2(args: argparse.Namespace) -> int:
    import msgspec

    res = run_ros2(args)
    if getattr(args, "json", False):
        print(msgspec.json.encode(res).decode())
        return 0
    lat, load = res["latency"], res["load"]
    added = (lat["ros_median_ms"] or float("nan")) - (lat["direct_median_ms"] or float("nan"))
    print(f"agv-nav bench e2e --ros2: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
    print(f"  odometry, 1 robot at {args.ros2_rate:g} Hz, {lat['sent']} samples")
    print(f"    direct agv/agv1/odom  median / p99 [ms]  "
          f"{lat['direct_median_ms']:.3f} / {lat['direct_p99_ms']:.3f}"
          f"   ({lat['direct_received']} received)")  # fmt: skip
    print(f"    ROS 2 /agv1/odom      median / p99 [ms]  "
          f"{lat['ros_median_ms']:.3f} / {lat['ros_p99_ms']:.3f}"
          f"   ({lat['ros_received']} received)")  # fmt: skip
    print(f"    added by the gateway, median [ms]          {added:.3f}   (target <= 1)")
    print(f"  load: {load['robots']} robots x 10 Hz for {load['seconds']:g} s: {load['sent']} sent, "
          f"{load['ros_received']} ROS 2 odometry received ({load['direct_received']} direct)")  # fmt: skip
    print(
        f"    ROS 2 latency under load, median / p99 [ms]  {load['ros_median_ms']:.3f}"
        f" / {load['ros_p99_ms']:.3f}"
    )
    print(f"    per robot: {dict(sorted(load['ros_per_robot'].items()))}")
    return 0

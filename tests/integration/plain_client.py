"""An independent Zenoh client: raw zenoh + plain msgpack, nothing from agv-nav.

Run as a script (``python plain_client.py ENDPOINT SECONDS``): it subscribes to
``agv/*/odom`` and ``agv/*/status``, decodes every sample with ``msgpack.unpackb`` and
prints one JSON line per status change and a final line with the odometry it saw.
"""

import json
import sys
import threading
import time

import msgpack
import zenoh


def main() -> int:
    endpoint, seconds = sys.argv[1], float(sys.argv[2])
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    lock = threading.Lock()
    seen = {"odom": 0, "last_odom": None, "states": [], "encodings": set()}
    done = threading.Event()

    def on_odom(sample):
        m = msgpack.unpackb(sample.payload.to_bytes())
        with lock:
            seen["odom"] += 1
            seen["last_odom"] = {k: m[k] for k in ("robot_id", "x", "y", "theta", "v", "w")}
            seen["encodings"].add(str(sample.encoding))

    def on_status(sample):
        m = msgpack.unpackb(sample.payload.to_bytes())
        with lock:
            if not seen["states"] or seen["states"][-1] != m["state"]:
                seen["states"].append(m["state"])
                print(
                    json.dumps(
                        {"key": str(sample.key_expr), "state": m["state"], "reason": m.get("reason", "")}
                    ),
                    flush=True,
                )
            if m["state"] == "reached":
                done.set()

    with zenoh.open(conf) as s:
        s.declare_subscriber("agv/*/odom", on_odom)
        s.declare_subscriber("agv/*/status", on_status)
        print(json.dumps({"ready": True}), flush=True)
        done.wait(seconds)
        time.sleep(0.2)
        with lock:
            out = dict(seen, encodings=sorted(seen["encodings"]))
    print(json.dumps({"final": out}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python3
"""Prints every fused pose as one JSON line (contract: docs/interfaces.md#6-consumers).

    pose_listener.py [--count N] [--timeout S] [--stale S]

Exit 0 after N poses (default 10), 3 when no pose arrives for S seconds (default 5), 2 on bad
usage, 1 when the bus cannot be joined. Stale/resumed events go to stderr, as in the others.
"""

import argparse
import json
import math
import os
import sys
import time

import trolley


def positive(v: str) -> float:
    x = float(v)
    if not x > 0:
        raise argparse.ArgumentTypeError(f"{v}: not a positive number")
    return x


def line(p: trolley.Pose) -> str:
    def num(x: float):
        return x if math.isfinite(x) else None

    # json.dumps writes floats with repr(): the shortest round-trip form, so values are bit-exact.
    return json.dumps({
        "seq": p.seq, "t": num(p.header.host_real_ns / 1e9), "lat": num(p.lat_deg),
        "lon": num(p.lon_deg), "east": num(p.east), "north": num(p.north), "yaw": num(p.yaw),
        "speed": num(p.speed), "mode": p.mode_name, "flags": p.flags, "age_s": num(p.age_s),
    })


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=positive, default=10)
    ap.add_argument("--timeout", type=positive, default=5.0)
    ap.add_argument("--stale", type=positive, default=0.03)
    args = ap.parse_args()  # exits 2 on bad usage
    try:
        client = trolley.Client(f"pose_listener_py_{os.getpid()}")
        poses = client.subscribe(trolley.Pose)
    except trolley.TrolleyError as e:
        print(f"pose_listener: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    last_pose = time.monotonic()
    stale = False
    printed = 0
    while printed < args.count:
        # Wake at the stale threshold (or the timeout), so that silence is noticed on time.
        until = args.timeout if stale else args.stale
        pose = poses.wait(max(until - (time.monotonic() - last_pose), 1e-4))
        gap = time.monotonic() - last_pose
        if pose is not None:
            if stale:
                print(json.dumps({"event": "resumed", "seq": pose.seq, "silent_s": gap}),
                      file=sys.stderr, flush=True)
                stale = False
            last_pose = time.monotonic()
            print(line(pose), flush=True)
            printed += 1
        elif gap >= args.timeout:
            print(f"pose_listener: no pose for {args.timeout:g} s", file=sys.stderr)
            return 3
        elif not stale and gap >= args.stale:
            stale = True
            print(json.dumps({"event": "stale", "silent_s": gap}), file=sys.stderr, flush=True)
            client.cleanup_dead_nodes()  # a SIGKILLed publisher's port, for its successor
    client.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())

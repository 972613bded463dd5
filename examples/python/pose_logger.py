#!/usr/bin/env python3
"""Logs the fused pose for a while and writes it with NumPy; optionally plots it live.

    pose_logger.py [--seconds S] [--out poses.npz] [--plot]

Every pose received is kept (oldest first, none skipped); at the end they are written as one
NumPy structured array (the Pose struct's fields, SI units, ENU) to ``--out`` and a summary is
printed: count, rate, lost samples, the distance driven and the largest step between poses.
``--plot`` draws the track live with matplotlib (if installed).
"""

import argparse
import sys
import time

import numpy as np

import trolley


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--out", default="poses.npz")
    ap.add_argument("--plot", action="store_true")
    args = ap.parse_args()
    plot = None
    if args.plot:
        import matplotlib.pyplot as plt  # only when asked

        plt.ion()
        fig, ax = plt.subplots()
        (track,) = ax.plot([], [], "-")
        ax.set_xlabel("east (m)")
        ax.set_ylabel("north (m)")
        ax.set_aspect("equal")
        plot = (plt, ax, track)

    poses = []
    with trolley.Client("pose_logger") as client:
        sub = client.subscribe(trolley.Pose)
        end = time.monotonic() + args.seconds
        next_draw = time.monotonic()
        while time.monotonic() < end:
            p = sub.wait(timeout=min(0.1, max(0.0, end - time.monotonic())))
            if p is not None:
                poses.append(p)
            if plot and poses and time.monotonic() >= next_draw:
                next_draw = time.monotonic() + 0.2
                plt_, ax, track = plot
                a = trolley.to_numpy(poses)
                track.set_data(a["position_enu"][:, 0], a["position_enu"][:, 1])
                ax.relim()
                ax.autoscale_view()
                plt_.pause(0.001)
        lost = sub.lost
    if not poses:
        print("pose_logger: no pose received", file=sys.stderr)
        return 3
    a = trolley.to_numpy(poses)
    np.savez_compressed(args.out, poses=a)
    en = a["position_enu"][:, :2]
    steps = np.linalg.norm(np.diff(en, axis=0), axis=1) if len(a) > 1 else np.zeros(1)
    span_s = (a["header"]["host_mono_ns"][-1] - a["header"]["host_mono_ns"][0]) * 1e-9
    print(f"{len(a)} poses in {span_s:.2f} s ({(len(a) - 1) / max(span_s, 1e-9):.1f} Hz), "
          f"{lost} lost, {steps.sum():.2f} m driven, largest step {steps.max():.3f} m -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

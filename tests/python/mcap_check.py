#!/usr/bin/env python3
"""An independent reader of trolley's MCAP files (the PyPI `mcap` package and its protobuf and
ROS 2 decoders, `jsonschema`, and `rosbags` for CDR).

    mcap_check.py FILE

Reads the whole file with CRC validation, checks the summary (statistics, a chunk index per
chunk, compressed chunks), decodes every message with its channel's schema — protobuf from
the embedded FileDescriptorSet, JSON validated against its JSON Schema, ROS 2 CDR with
mcap-ros2-support from the embedded `ros2msg` text AND with rosbags' own ROS 2 Humble type
definitions (so the encoding matches real ROS 2 types, not only our schema) — and prints one
JSON object: the profile, per-topic schema names, encodings and counts, the compression, and
a few decoded values for the caller to compare with what it published. Exit 1 on any
failure, with the reason on stderr.
"""

import json
import math
import sys

import jsonschema
from mcap.decoder import DecoderFactory
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory
from rosbags.typesys import Stores, get_typestore

HUMBLE = get_typestore(Stores.ROS2_HUMBLE)


def fail(msg):
    print(msg, file=sys.stderr)
    sys.exit(1)


class JsonDecoderFactory(DecoderFactory):
    """JSON messages, each validated against its channel's JSON Schema."""

    def decoder_for(self, message_encoding, schema):
        if message_encoding != "json" or schema is None or schema.encoding != "jsonschema":
            return None
        validator = jsonschema.Draft202012Validator(json.loads(schema.data))

        def decode(data):
            value = json.loads(data)
            errors = list(validator.iter_errors(value))
            if errors:
                raise ValueError(f"{schema.name}: {errors[0].message}")
            return value

        return decode


def close(a, b):
    return a == b or (math.isfinite(a) and math.isfinite(b) and abs(a - b) <= 1e-9 * max(1.0, abs(a)))


def check_ros2_fields(name, ours, theirs):
    """The fields both decoders agree on, per type."""
    if name == "nav_msgs/msg/Odometry":
        pairs = [
            (ours.pose.pose.position.x, theirs.pose.pose.position.x),
            (ours.pose.pose.orientation.w, theirs.pose.pose.orientation.w),
            (ours.twist.twist.linear.x, theirs.twist.twist.linear.x),
            (ours.pose.covariance[35], float(theirs.pose.covariance[35])),
        ]
        same_frames = (ours.header.frame_id, ours.child_frame_id) == (
            theirs.header.frame_id,
            theirs.child_frame_id,
        )
    elif name == "sensor_msgs/msg/NavSatFix":
        pairs = [
            (ours.latitude, theirs.latitude),
            (ours.longitude, theirs.longitude),
            (ours.position_covariance[0], float(theirs.position_covariance[0])),
        ]
        same_frames = ours.header.frame_id == theirs.header.frame_id
    elif name == "sensor_msgs/msg/Imu":
        pairs = [
            (ours.angular_velocity.z, theirs.angular_velocity.z),
            (ours.linear_acceleration.z, theirs.linear_acceleration.z),
        ]
        same_frames = ours.header.frame_id == theirs.header.frame_id
    elif name == "tf2_msgs/msg/TFMessage":
        if len(ours.transforms) != len(theirs.transforms):
            return False
        pairs = [
            (a.transform.translation.x, b.transform.translation.x)
            for a, b in zip(ours.transforms, theirs.transforms)
        ]
        same_frames = all(
            a.child_frame_id == b.child_frame_id for a, b in zip(ours.transforms, theirs.transforms)
        )
    else:
        return False
    stamp_ok = (ours.header.stamp.sec, ours.header.stamp.nanosec) == (
        theirs.header.stamp.sec,
        theirs.header.stamp.nanosec,
    ) if hasattr(ours, "header") else True
    return same_frames and stamp_ok and all(close(a, b) for a, b in pairs)


def main():
    path = sys.argv[1]
    with open(path, "rb") as f:
        reader = make_reader(
            f,
            validate_crcs=True,
            decoder_factories=[
                ProtobufDecoderFactory(),
                Ros2DecoderFactory(),
                JsonDecoderFactory(),
            ],
        )
        header = reader.get_header()
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            fail("no summary section with statistics")
        if not summary.chunk_indexes:
            fail("no chunk indexes")
        compressions = sorted({c.compression for c in summary.chunk_indexes})
        if compressions != ["zstd"]:
            fail(f"chunks compressed as {compressions}, not zstd")
        if summary.statistics.chunk_count != len(summary.chunk_indexes):
            fail("a chunk without its index")

        topics = {}
        for cid, ch in summary.channels.items():
            schema = summary.schemas.get(ch.schema_id)
            t = topics.setdefault(
                ch.topic,
                {
                    "schema": schema.name if schema else None,
                    "schema_encoding": schema.encoding if schema else None,
                    "message_encoding": ch.message_encoding,
                    "count": 0,
                    "summary_count": 0,
                },
            )
            t["summary_count"] += summary.statistics.channel_message_counts.get(cid, 0)

        samples = {}
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            t = topics[channel.topic]
            t["count"] += 1
            if channel.message_encoding == "cdr":
                theirs = HUMBLE.deserialize_cdr(message.data, schema.name)
                if not check_ros2_fields(schema.name, decoded, theirs):
                    fail(f"{channel.topic}: mcap-ros2-support and rosbags disagree")
            samples.setdefault(channel.topic, []).append(decoded)

        for topic, t in topics.items():
            if t["count"] != t["summary_count"]:
                fail(f"{topic}: {t['count']} messages read, the summary says {t['summary_count']}")

    out = {
        "profile": header.profile,
        "topics": topics,
        "compression": compressions,
        "chunks": len(summary.chunk_indexes),
    }
    pose = samples.get("/trolley/pose")
    if pose:
        out["last_pose_xy"] = [pose[-1].pose.position.x, pose[-1].pose.position.y]
        out["last_pose_stamp"] = pose[-1].timestamp.seconds + pose[-1].timestamp.nanos * 1e-9
    fix = samples.get("/trolley/fix")
    if fix and hasattr(fix[-1], "position_covariance"):
        out["last_fix_covariance"] = list(fix[-1].position_covariance)
    odom = samples.get("/trolley/odom")
    if odom:
        o = odom[-1]
        out["last_odom_xy"] = [o.pose.pose.position.x, o.pose.pose.position.y]
        out["last_odom_stamp"] = o.header.stamp.sec + o.header.stamp.nanosec * 1e-9
        out["odom_frames"] = [o.header.frame_id, o.child_frame_id]
    static = samples.get("/tf_static")
    if static:
        out["tf_static_children"] = [t.child_frame_id for t in static[0].transforms]
    raw = samples.get("/trolley/raw/vn300")
    if raw:
        out["first_vn300_chunk"] = raw[0]
    print(json.dumps(out))


if __name__ == "__main__":
    main()

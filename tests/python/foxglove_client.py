#!/usr/bin/env python3
"""An independent foxglove.websocket.v1 client (Python `websockets` + `protobuf`), for the tests.

    foxglove_client.py URL --count N [--vanish] [--protocol NAME]

Connects with the subprotocol, checks serverInfo, collects the channel advertisements, subscribes
to every channel, decodes each message with the schema its channel advertised (protobuf from the
advertised FileDescriptorSet, or JSON), and prints one JSON line per message of /trolley/pose and
/trolley/fix: {"topic", "log_time_ns", "x", "y", "z"} (fix: latitude/longitude/covariance). First
line: {"advertised": {topic: schemaName}}. With --vanish it drops the TCP connection without a
close handshake after a few messages (a client that disappears mid-stream).
"""

import argparse
import asyncio
import base64
import json
import struct
import sys

import websockets
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

PROTOCOL = "foxglove.websocket.v1"  # the contract's name (the SDK's own is foxglove.sdk.v1)


def decoder(channel):
    if channel["encoding"] == "json":
        return lambda b: json.loads(b)
    assert channel["encoding"] == "protobuf", channel
    assert channel["schemaEncoding"] == "protobuf", channel
    fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))
    return cls.FromString


async def run(url, count, vanish, protocol):
    async with websockets.connect(url, subprotocols=[protocol], max_size=None) as ws:
        assert ws.subprotocol == protocol, ws.subprotocol
        info = json.loads(await ws.recv())
        assert info["op"] == "serverInfo", info
        channels = {}
        # Advertisements come right after serverInfo.
        while True:
            try:
                msg = await asyncio.wait_for(ws.recv(), timeout=2.0)
            except asyncio.TimeoutError:
                break
            if isinstance(msg, str):
                m = json.loads(msg)
                if m["op"] == "advertise":
                    for c in m["channels"]:
                        channels[c["id"]] = c
                if any(c["topic"] == "/trolley/pose" for c in channels.values()) and \
                        any(c["topic"] == "/trolley/fix" for c in channels.values()):
                    break
        print(json.dumps({"advertised": {c["topic"]: c["schemaName"] for c in channels.values()}}),
              flush=True)
        subs = {}
        for i, (cid, c) in enumerate(channels.items()):
            subs[i + 1] = (c, decoder(c))
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": sid, "channelId": c["id"]} for sid, (c, _) in subs.items()]}))
        printed = 0
        seen = 0
        while printed < count:
            msg = await asyncio.wait_for(ws.recv(), timeout=10.0)
            if isinstance(msg, str):
                continue
            if msg[0] != 0x01:  # messageData
                continue
            sid, log_time = struct.unpack_from("<IQ", msg, 1)
            c, decode = subs[sid]
            value = decode(msg[13:])  # every message must decode with its channel's schema
            seen += 1
            if vanish and seen > 20:
                ws.transport.abort()
                return
            if c["topic"] == "/trolley/pose":
                p = value.pose.position
                print(json.dumps({"topic": c["topic"], "log_time_ns": log_time, "frame": value.frame_id,
                                  "x": p.x, "y": p.y, "z": p.z}), flush=True)
                printed += 1
            elif c["topic"] == "/trolley/fix":
                print(json.dumps({"topic": c["topic"], "log_time_ns": log_time,
                                  "lat": value.latitude, "lon": value.longitude,
                                  "cov": list(value.position_covariance)}), flush=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("url")
    ap.add_argument("--count", type=int, default=50)
    ap.add_argument("--vanish", action="store_true")
    ap.add_argument("--protocol", default=PROTOCOL)
    a = ap.parse_args()
    asyncio.run(run(a.url, a.count, a.vanish, a.protocol))
    return 0


if __name__ == "__main__":
    sys.exit(main())

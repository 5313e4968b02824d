#!/usr/bin/env python3
"""Writes the NT4 fuzz targets' seeds: server text frames (JSON) and binary frames (MessagePack) as the NT4 spec
describes them. Run by fuzz/seeds/make_seeds; needs python3-msgpack (scripts/setup installs it)."""
import json
import os
import sys

import msgpack

out = sys.argv[1]
text_dir = os.path.join(out, "nt4_text")
binary_dir = os.path.join(out, "nt4_binary")
os.makedirs(text_dir, exist_ok=True)
os.makedirs(binary_dir, exist_ok=True)


def text(name, value):
    with open(os.path.join(text_dir, name), "w") as f:
        f.write(value if isinstance(value, str) else json.dumps(value, separators=(",", ":")))


def binary(name, messages):
    with open(os.path.join(binary_dir, name), "wb") as f:
        for m in messages:
            f.write(msgpack.packb(m, use_bin_type=True))


announce = {"method": "announce", "params": {"name": "/photonvision/cam/latencyMillis", "id": 3, "type": "double",
                                             "pubuid": 0, "properties": {"persistent": False}}}
text("announce.json", [announce])
text("announce-input.json", [{"method": "announce", "params": {"name": "/limelight-cam/robot_orientation_set", "id": 7,
                                                               "type": "double[]", "properties": {}}}])
text("unannounce.json", [{"method": "unannounce", "params": {"name": "/limelight-cam/robot_orientation_set", "id": 7}}])
text("properties.json", [{"method": "properties", "params": {"name": "/photonvision/cam/latencyMillis", "ack": True,
                                                             "update": {"retained": True}}}])
text("single-object.json", announce)
text("type-conflict.json", [{"method": "announce", "params": {"name": "/photonvision/cam/latencyMillis", "id": 4,
                                                              "type": "string", "pubuid": 0, "properties": {}}}])
text("unknown-method.json", [{"method": "bogus", "params": {}}, announce])
text("deep.json", "[" * 70 + "]" * 70)

binary("rtt-reply.bin", [[-1, 1_000_200, 2, 1_000_000]])
binary("orientation.bin", [[7, 5_000_000, 17, [90.0, 0.0, 0.0, 0.0, 0.0, 0.0]]])
binary("gyro-double.bin", [[8, 5_000_000, 1, 12.5], [8, 5_000_100, 2, 13]])
binary("float-int-arrays.bin", [[7, 1, 18, [1.5, 2.5]], [7, 2, 19, [1, 2, 3]]])
binary("string-raw-bool.bin", [[9, 1, 4, "text"], [9, 2, 5, b"\x00\x01raw"], [9, 3, 0, True], [9, 4, 16, [True, False]]])
binary("mismatched-type.bin", [[8, 1, 1, "not a double"], [8, 2], [1, 2, 3, 4, 5]])
binary("float32.bin", [[8, 1, 3, 1.25]])

#!/usr/bin/python3
"""A small NT 4.1/4.0 test server for fovea's interop test (loopback only).

Implements what the interop test needs of the spec (../shared/notes/networktables4.adoc): subprotocol
negotiation (4.1 preferred, 4.0 for clients whose name starts with --v40-prefix), publish/unpublish/subscribe/
setproperties, announce (with pubuid to the publisher), cached values sent on subscribe, value forwarding,
RTT replies on topic -1 stamped with this server's clock (CLOCK_MONOTONIC + --offset-us, so the test knows
exactly what a correct client must convert to), WebSocket pings to 4.1 clients only, and PhotonVision's UDP
TimeSyncServer (TSP v1) on the same port number with the same clock.

It also checks what fovea sends and writes the findings to --stats (JSON, rewritten every 0.25 s):
  * every topic's type string as announced, value count, and whether each value's wire type matches;
  * the time-sync error: for /fovea/<camera>/capture_local_us the value is the capture time in the client's
    CLOCK_MONOTONIC, so the message timestamp must equal value + offset; the error is that difference;
  * the first fovea value after start (seconds since the server started listening);
  * the photonstruct schemas: MD5 of each /.schema/photonstruct:<Name>:<uuid> text equals <uuid>;
  * PhotonPipelineResult rawBytes decoded (photon-serde little-endian) and compared with the fovea topics.
"""
import argparse
import asyncio
import hashlib
import json
import os
import struct
import sys
import time

import msgpack
import websockets
from websockets.legacy.server import WebSocketServerProtocol

V41 = "v4.1.networktables.first.wpi.edu"
V40 = "networktables.first.wpi.edu"
TYPE_CODES = {"boolean": 0, "double": 1, "int": 2, "float": 3, "string": 4, "json": 4, "boolean[]": 16,
              "double[]": 17, "int[]": 18, "float[]": 19, "string[]": 20}


def type_code(type_string):
    return TYPE_CODES.get(type_string, 5)  # any other string is raw (spec, "Supported Data Types")


def now_us(offset_us):
    return time.monotonic_ns() // 1000 + offset_us


def decode_photon_result(data):
    """photon-serde PhotonPipelineResult -> dict (raises on malformed or trailing bytes)."""
    pos = 0

    def take(fmt):
        nonlocal pos
        size = struct.calcsize(fmt)
        if pos + size > len(data):
            raise ValueError("truncated at byte %d" % pos)
        values = struct.unpack_from(fmt, data, pos)
        pos += size
        return values

    seq, capture, publish, pong = take("<qqqq")
    (count,) = take("<b")
    targets = []
    for _ in range(count):
        yaw, pitch, area, skew = take("<dddd")
        fid, objid = take("<ii")
        (conf,) = take("<f")
        best = take("<7d")
        alt = take("<7d")
        (amb,) = take("<d")
        corners = []
        for _ in range(2):
            (nc,) = take("<b")
            corners.append([take("<dd") for _ in range(nc)])
        targets.append({"yaw": yaw, "pitch": pitch, "area": area, "skew": skew, "id": fid, "objDetectId": objid,
                        "conf": conf, "best": best, "alt": alt, "ambiguity": amb, "corners": corners})
    (present,) = take("<b")
    multitag = None
    if present:
        best = take("<7d")
        alt = take("<7d")
        err = take("<ddd")
        (nids,) = take("<b")
        ids = [take("<h")[0] for _ in range(nids)]
        multitag = {"best": best, "alt": alt, "errors": err, "ids": ids}
    if pos != len(data):
        raise ValueError("%d trailing bytes" % (len(data) - pos))
    return {"sequence": seq, "capture_us": capture, "publish_us": publish, "since_pong_us": pong,
            "targets": targets, "multitag": multitag}


class Topic:
    def __init__(self, name, tid, type_string, properties):
        self.name, self.id, self.type, self.properties = name, tid, type_string, properties
        self.publishers = set()  # (client id, pubuid)
        self.value = None  # (timestamp, type code, value)
        self.count = 0
        self.bad_type = 0


class Server:
    def __init__(self, args):
        self.args = args
        self.offset = args.offset_us
        self.topics = {}
        self.next_topic_id = 1
        self.clients = {}
        self.next_client = 1
        self.started = time.monotonic()
        self.stats = {"offset_us": self.offset, "clients": {}, "first_fovea_value_s": None, "sync_errors_us": [],
                      "sync_error_max_us": None, "photon": {"decoded": 0, "errors": [], "checks": 0, "mismatch": []},
                      "schemas": {}, "topics": {}, "probes": 0, "malformed": 0, "values": 0}
        self.latest = {}  # topic name -> (timestamp, value) for cross-checks

    # --- protocol ---
    def matches(self, sub, name):
        opts = sub["options"]
        for t in sub["topics"]:
            if opts.get("prefix"):
                if name.startswith(t) and (not name.startswith("$") or t.startswith("$")):
                    return True
            elif name == t:
                return True
        return False

    def subscribed(self, client, name):
        return any(self.matches(s, name) for s in client["subs"].values())

    async def send_text(self, client, messages):
        try:
            await client["ws"].send(json.dumps(messages))
        except websockets.ConnectionClosed:
            pass

    async def send_binary(self, client, messages):
        try:
            await client["ws"].send(b"".join(msgpack.packb(m, use_bin_type=True) for m in messages))
        except websockets.ConnectionClosed:
            pass

    def announce_msg(self, topic, pubuid=None):
        params = {"name": topic.name, "id": topic.id, "type": topic.type, "properties": topic.properties}
        if pubuid is not None:
            params["pubuid"] = pubuid
        return {"method": "announce", "params": params}

    async def announce_to(self, client, topic, pubuid=None):
        if topic.id in client["announced"] and pubuid is None:
            return
        client["announced"].add(topic.id)
        await self.send_text(client, [self.announce_msg(topic, pubuid)])

    async def on_text(self, client, text):
        try:
            messages = json.loads(text)
        except ValueError:
            self.stats["malformed"] += 1
            return
        if isinstance(messages, dict):
            messages = [messages]
        for m in messages:
            if not isinstance(m, dict) or not isinstance(m.get("params"), dict):
                self.stats["malformed"] += 1
                continue
            method, p = m.get("method"), m["params"]
            if method == "publish":
                name, pubuid, type_string = p["name"], p["pubuid"], p["type"]
                topic = self.topics.get(name)
                if topic is None:
                    topic = Topic(name, self.next_topic_id, type_string, p.get("properties") or {})
                    self.next_topic_id += 1
                    self.topics[name] = topic
                    self.stats["topics"][name] = {"type": type_string, "count": 0, "bad_type": 0,
                                                  "client": client["name"]}
                    for other in self.clients.values():
                        if other is not client and self.subscribed(other, name):
                            await self.announce_to(other, topic)
                topic.publishers.add((client["id"], pubuid))
                client["pubs"][pubuid] = topic
                await self.announce_to(client, topic, pubuid)
            elif method == "unpublish":
                topic = client["pubs"].pop(p.get("pubuid"), None)
                if topic is not None:
                    topic.publishers.discard((client["id"], p.get("pubuid")))
            elif method == "setproperties":
                topic = self.topics.get(p.get("name"))
                if topic is not None:
                    for k, v in (p.get("update") or {}).items():
                        if v is None:
                            topic.properties.pop(k, None)
                        else:
                            topic.properties[k] = v
            elif method == "subscribe":
                client["subs"][p["subuid"]] = {"topics": p.get("topics", []), "options": p.get("options") or {}}
                for topic in list(self.topics.values()):
                    if self.matches(client["subs"][p["subuid"]], topic.name):
                        await self.announce_to(client, topic)
                        if topic.value is not None and not client["subs"][p["subuid"]]["options"].get("topicsonly"):
                            ts, code, value = topic.value
                            await self.send_binary(client, [[topic.id, ts, code, value]])
            elif method == "unsubscribe":
                client["subs"].pop(p.get("subuid"), None)
            else:
                self.stats["malformed"] += 1

    async def on_binary(self, client, data):
        unpacker = msgpack.Unpacker(raw=False)
        unpacker.feed(data)
        forward = {}
        for m in unpacker:
            if not isinstance(m, list) or len(m) != 4:
                self.stats["malformed"] += 1
                continue
            pid, ts, code, value = m
            if pid == -1:
                self.stats["probes"] += 1
                await self.send_binary(client, [[-1, now_us(self.offset), code, value]])
                continue
            topic = client["pubs"].get(pid)
            if topic is None:
                continue
            self.check_value(client, topic, ts, code, value)
            if code != type_code(topic.type):
                continue
            if topic.value is None or ts >= topic.value[0]:
                topic.value = (ts, code, value)
            for other in self.clients.values():
                if other is not client and self.subscribed_cached(other, topic.name):
                    forward.setdefault(other["id"], []).append((topic, [topic.id, ts, code, value]))
        for cid, items in forward.items():
            other = self.clients.get(cid)
            if other is not None:
                for topic, _ in items:
                    if topic.id not in other["announced"]:
                        await self.announce_to(other, topic)
                await self.send_binary(other, [m for _, m in items])

    def subscribed_cached(self, client, name):
        cache = client.setdefault("match_cache", {})
        key = (name, len(client["subs"]))
        if key not in cache:
            cache[key] = self.subscribed(client, name)
        return cache[key]

    # --- checks ---
    def check_value(self, client, topic, ts, code, value):
        entry = self.stats["topics"][topic.name]
        entry["count"] += 1
        self.stats["values"] += 1
        if code != type_code(topic.type):
            entry["bad_type"] += 1
        if topic.name.startswith("/fovea/") and self.stats["first_fovea_value_s"] is None and ts != 0:
            self.stats["first_fovea_value_s"] = time.monotonic() - self.started
        self.latest[topic.name] = (ts, value)
        if topic.name.endswith("/capture_local_us"):
            err = ts - (value + self.offset)
            self.stats["sync_errors_us"].append(err)
            del self.stats["sync_errors_us"][:-200]
            self.stats["sync_error_samples_total"] = self.stats.get("sync_error_samples_total", 0) + 1
            worst = self.stats["sync_error_max_us"]
            self.stats["sync_error_max_us"] = abs(err) if worst is None else max(worst, abs(err))
        if topic.name.startswith("/.schema/photonstruct:"):
            uuid = topic.name.rsplit(":", 1)[1]
            self.stats["schemas"][topic.name] = hashlib.md5(bytes(value)).hexdigest() == uuid
        if topic.name.startswith("/.schema/struct:"):
            self.stats["schemas"][topic.name] = len(value) > 0
        if topic.name.endswith("/rawBytes"):
            self.check_photon(topic.name, ts, bytes(value))

    def check_photon(self, name, ts, data):
        ph = self.stats["photon"]
        try:
            r = decode_photon_result(data)
        except (ValueError, struct.error) as e:
            ph["errors"].append(str(e))
            del ph["errors"][:-10]
            return
        ph["decoded"] += 1
        # The metadata's capture time and the NT timestamp are both the capture time in the server's time base,
        # one through the TSP offset, the other through NT4's: equal within 1 ms.
        ph["capture_vs_nt_max_us"] = max(ph.get("capture_vs_nt_max_us", 0), abs(r["capture_us"] - ts))
        if abs(r["capture_us"] - ts) > 1000:
            ph["mismatch"].append("capture_us %d != timestamp %d" % (r["capture_us"], ts))
        # Its target yaw must equal the targetYaw topic of the same frame, sent in the same batch before it.
        yaw = self.latest.get(name.replace("rawBytes", "targetYaw"))
        if r["targets"] and yaw is not None and yaw[0] == ts:
            ph["checks"] += 1
            best = max(r["targets"], key=lambda t: t["area"])
            if abs(best["yaw"] - yaw[1]) > 1e-9:
                ph["mismatch"].append("yaw %r != targetYaw %r" % (best["yaw"], yaw[1]))
        del ph["mismatch"][:-10]
        ph["last"] = {"sequence": r["sequence"], "targets": len(r["targets"]),
                      "multitag_ids": r["multitag"]["ids"] if r["multitag"] else None,
                      "since_pong_us": r["since_pong_us"]}

    def write_stats(self):
        if not self.args.stats:
            return
        tmp = self.args.stats + ".tmp"
        with open(tmp, "w") as f:
            out = dict(self.stats)
            out["sync_errors_us"] = self.stats["sync_errors_us"][-50:]
            out["sync_error_samples"] = self.stats.get("sync_error_samples_total", 0)
            json.dump(out, f, indent=1)
        os.replace(tmp, self.args.stats)

    # --- connections ---
    async def handler(self, ws, path=None):
        path = ws.path
        name = path[len("/nt/"):] if path.startswith("/nt/") else path
        cid = self.next_client
        self.next_client += 1
        client = {"id": cid, "name": name, "ws": ws, "pubs": {}, "subs": {}, "announced": set()}
        self.clients[cid] = client
        self.stats["clients"][name] = {"subprotocol": ws.subprotocol, "connected_s": time.monotonic() - self.started}
        pinger = asyncio.ensure_future(self.ping_loop(ws)) if ws.subprotocol == V41 else None
        try:
            async for message in ws:
                if isinstance(message, str):
                    await self.on_text(client, message)
                else:
                    await self.on_binary(client, message)
        except websockets.ConnectionClosed:
            pass
        finally:
            if pinger:
                pinger.cancel()
            del self.clients[cid]
            for pubuid, topic in client["pubs"].items():
                topic.publishers.discard((cid, pubuid))

    async def ping_loop(self, ws):
        # Spec 4.1: servers ping too; never on 4.0 connections.
        while True:
            await asyncio.sleep(0.2)
            try:
                pong = await ws.ping()
            except websockets.ConnectionClosed:
                return
            # Nobody waits for the pong; retrieve its outcome so a closed connection logs nothing.
            pong.add_done_callback(lambda f: f.cancelled() or f.exception())

    async def stats_loop(self):
        while True:
            self.write_stats()
            await asyncio.sleep(0.25)


class TspProtocol(asyncio.DatagramProtocol):
    """PhotonVision's TimeSyncServer (TSP v1) on UDP, same port number: pong = ping's client time + server time."""

    def __init__(self, server):
        self.server = server

    def connection_made(self, transport):
        self.transport = transport

    def datagram_received(self, data, addr):
        st = self.server.stats.setdefault("tsp", {"pings": 0, "bad": 0})
        if len(data) != 10 or data[0] != 1 or data[1] != 1:
            st["bad"] += 1
            return
        st["pings"] += 1
        client_us = struct.unpack_from("<Q", data, 2)[0]
        self.transport.sendto(struct.pack("<BBQQ", 1, 2, client_us, now_us(self.server.offset)), addr)


def make_protocol(v40_prefixes):
    class NtProtocol(WebSocketServerProtocol):
        def select_subprotocol(self, client_subprotocols, server_subprotocols):
            name = self.path[len("/nt/"):] if self.path.startswith("/nt/") else ""
            if any(name.startswith(p) for p in v40_prefixes) and V40 in client_subprotocols:
                return V40
            for p in (V41, V40):
                if p in client_subprotocols:
                    return p
            return None

    return NtProtocol


async def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--port", type=int, default=5810)
    ap.add_argument("--offset-us", type=int, default=0, help="server clock = CLOCK_MONOTONIC + this")
    ap.add_argument("--stats", default="")
    ap.add_argument("--v40-prefix", action="append", default=[], help="clients named so get 4.0")
    ap.add_argument("--seconds", type=float, default=60, help="stop after this long (bounded run)")
    args = ap.parse_args()
    server = Server(args)
    async with websockets.serve(server.handler, "127.0.0.1", args.port, subprotocols=[V41, V40],
                                create_protocol=make_protocol(args.v40_prefix), ping_interval=None,
                                max_size=1 << 20):
        server.started = time.monotonic()
        await asyncio.get_running_loop().create_datagram_endpoint(lambda: TspProtocol(server),
                                                                  local_addr=("127.0.0.1", args.port))
        print(json.dumps({"event": "listening", "port": args.port, "offset_us": args.offset_us}), flush=True)
        stats = asyncio.ensure_future(server.stats_loop())
        await asyncio.sleep(args.seconds)
        stats.cancel()
        server.write_stats()


if __name__ == "__main__":
    try:
        asyncio.run(main())
    except KeyboardInterrupt:
        sys.exit(0)

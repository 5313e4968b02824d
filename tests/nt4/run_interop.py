#!/usr/bin/python3
"""fovea's NT4 interop test (scripts/test --only nt4), on loopback, bounded in time.

  run_interop.py --tests BUILD/tests/fovea_fw_tests --node-modules DIR [--seconds 12] [--fovea BUILD/firmware/fovea]

1. Starts tests/nt4/nt4_server.py (clock = CLOCK_MONOTONIC + 123456789 us), fovea's interop publisher (the
   hidden Catch test "[.nt4interop]": one camera, every topic set, 50 results/s) and ntcore-ts-client@3.1.3
   (tests/nt4/ts_client.js), which the server puts on 4.0 and which subscribes through the server.
2. Kills the server (SIGKILL) mid-stream and restarts it with another clock (one that reads 1 s at the
   restart, like a freshly booted roboRIO).
3. Checks: subprotocols; every expected topic with its type and no wrongly typed value; fovea's timestamps
   against the server's clock within 1 ms before and after the restart; fovea's values flowing again within
   2 s of the restart; the PhotonVision packed results and schema UUIDs; what the third-party client saw
   (names, types, values consistent with each other, timestamps against the server clock); the robot input
   fovea read from the third-party client.
4. With --fovea: the daemon itself. `fovea run` on the host-sim board (its simulated front camera with every
   topic set, tags, notes and sfm) publishes to a fresh server while ntcore-ts-client subscribes; checks that every
   topic arrives with its type, that robot poses and tag counts flow, and that the pose each NT4 frame carries
   is the pose the daemon logged for the same capture time in results.jsonl, and so are its sfm state and map size.
   Then `fovea record` of the same camera while ntcore-ts-client publishes a robot turning at 45 deg/s as
   robot_orientation_set: frames.csv must hold each frame's heading at its capture time.
Prints one line per check and "N passed, M failed".
"""
import argparse
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
CAM = "front"
# Topic -> type string fovea must announce (docs/NT4.md).
EXPECTED = {
    **{f"/fovea/{CAM}/{n}": t for n, t in [
        ("has_pose", "boolean"), ("robot_pose", "double[]"), ("robot_pose2d", "double[]"), ("std_devs", "double[]"),
        ("tag_count", "int"), ("tag_ids", "int[]"), ("tags", "double[]"), ("note_count", "int"),
        ("notes", "double[]"), ("note_best", "double[]"), ("sfm_state", "int"), ("sfm_map_points", "int"),
        ("sfm_robot_pose", "double[]"),
        ("fps", "double"), ("latency_ms", "double"), ("heartbeat", "int"), ("capture_local_us", "int"),
        ("rx", "double"), ("ry", "double"), ("theta", "double"), ("ntags", "int"), ("time", "double")]},
    **{f"/limelight-{CAM}/{n}": t for n, t in [
        ("tv", "double"), ("tx", "double"), ("ty", "double"), ("txnc", "double"), ("tync", "double"),
        ("ta", "double"), ("tid", "double"), ("tl", "double"), ("cl", "double"), ("hb", "double"),
        ("botpose", "double[]"), ("botpose_wpiblue", "double[]"), ("botpose_wpired", "double[]"),
        ("targetpose_cameraspace", "double[]"), ("camerapose_targetspace", "double[]"),
        ("rawfiducials", "double[]")]},
    **{f"/photonvision/{CAM}/{n}": t for n, t in [
        ("rawBytes", "photonstruct:PhotonPipelineResult:4b2ff16a964b5e2bf04be0c1454d91c4"), ("heartbeat", "int"),
        ("latencyMillis", "double"), ("hasTarget", "boolean"), ("targetYaw", "double"), ("targetPitch", "double"),
        ("targetArea", "double"), ("targetSkew", "double"), ("targetPose", "double[]")]},
    "/photonvision/version": "string",
}

results = []


def check(name, ok, detail=""):
    results.append(ok)
    print(("PASS " if ok else "FAIL ") + name + (": " + detail if detail else ""), flush=True)


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(port, offset_us, stats, seconds):
    p = subprocess.Popen([sys.executable, os.path.join(HERE, "nt4_server.py"), "--port", str(port), "--offset-us",
                          str(offset_us), "--stats", stats, "--v40-prefix", "ntcore-ts-", "--seconds", str(seconds)],
                         stdout=subprocess.PIPE, text=True)
    line = p.stdout.readline()  # {"event": "listening"}
    if "listening" not in line:
        raise SystemExit("test server did not start: " + line)
    return p, time.monotonic()


def load(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return {}


def daemon_board(path):
    """host-sim's front camera with every topic set; written next to the logs (the board format: docs/BOARDS.md)."""
    board = {
        "name": "nt4-interop", "layout": "builtin:2024-crescendo",
        "nt4": {"server": "127.0.0.1", "client_name": "fovea-daemon"},
        "cameras": [{
            "name": CAM, "backend": "sim", "identity": "sim:front", "width_px": 1280, "height_px": 720, "fps": 30,
            "hfov_deg": 70, "mount": {"x_m": 0.30, "y_m": 0.0, "z_m": 0.50, "pitch_deg": 10},
            "pipelines": ["tags", "note", "sfm"], "nt4": {"sets": ["fovea", "seed", "limelight", "photonvision"]}}],
    }
    with open(path, "w") as f:
        json.dump(board, f)


def daemon_phase(args, w):
    board = w("daemon-board.json")
    daemon_board(board)
    # The sim renders its frames once into the cache (tens of seconds on a cold cache): warm it without NT4
    # first, so the timed phase below measures publishing, not rendering.
    warm = subprocess.run([args.fovea, "run", "--board", board, "--nt4", "off", "--frames", "1", "--quiet"],
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, timeout=900)
    if warm.returncode != 0:
        check("fovea run starts on the interop board", False, warm.stderr.strip()[-300:])
        return
    port = free_port()
    offset = 555_000_000
    server, _ = start_server(port, offset, w("s3.json"), args.seconds + 10)
    ts_env = dict(os.environ, NODE_PATH=args.node_modules)
    ts_client = subprocess.Popen(["node", os.path.join(HERE, "ts_client.js"), "--port", str(port), "--seconds",
                                  str(args.seconds), "--out", w("ts3.json")], env=ts_env,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(1.0)  # the client publishes robot_orientation_set and subscribes first (its quirk)
    logs = w("daemon-logs")
    if os.path.isdir(logs):
        for n in os.listdir(logs):
            os.remove(os.path.join(logs, n))
    daemon = subprocess.run([args.fovea, "run", "--board", board, "--nt4", "127.0.0.1:%d" % port, "--duration-s",
                             str(max(3.0, args.seconds - 3.0)), "--log-dir", logs, "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=args.seconds + 120)
    ts_client.wait(timeout=args.seconds + 30)
    time.sleep(0.4)
    server.send_signal(signal.SIGTERM)
    server.wait(timeout=10)
    nt4_line = [l for l in daemon.stdout.splitlines() if "summary: nt4" in l]
    check("fovea run published over NT4 and exited 0", daemon.returncode == 0 and bool(nt4_line),
          (nt4_line[0].split("summary: ")[1] if nt4_line else daemon.stdout.strip()[-300:]))
    s3, ts3 = load(w("s3.json")), load(w("ts3.json"))
    topics = s3.get("topics", {})
    missing = [n for n in EXPECTED if n not in topics]
    wrong = [n for n in EXPECTED if n in topics and topics[n]["type"] != EXPECTED[n]]
    bad = [n for n, t in topics.items() if t["bad_type"]]
    check("daemon: every expected topic announced with its type and wire type", not missing and not wrong and not bad,
          "missing %s wrong %s bad %s" % (missing[:5], wrong[:5], bad[:5]) if missing or wrong or bad
          else "%d topics" % len(EXPECTED))
    e3 = s3.get("sync_error_max_us")
    check("daemon: capture timestamps in the server's time base within 1 ms", e3 is not None and e3 <= 1000,
          "max |error| %s us over %s values" % (e3, s3.get("sync_error_samples")))
    seen = ts3.get("topics", {})

    def samples(name):
        return seen.get(name, {}).get("samples", [])

    poses = [s for s in samples(f"/fovea/{CAM}/robot_pose") if s["ts"]]
    counts = [s["value"] for s in samples(f"/fovea/{CAM}/tag_count")]
    check("daemon: ntcore-ts-client receives robot poses and tag counts from the sim camera",
          len(poses) > 10 and max(counts, default=0) > 0,
          "%d poses, tag counts up to %s" % (len(poses), max(counts, default=None)))
    # The pose of each NT4 frame is the pose the daemon logged for that capture: pair robot_pose with
    # capture_local_us by NT timestamp, then look the local capture time up in results.jsonl.
    local_of = {s["ts"]: s["value"] for s in samples(f"/fovea/{CAM}/capture_local_us") if s["ts"]}
    logged = {}
    logged_sfm = {}  # capture_us -> (sfm_state as NT4 numbers it, landmarks)
    gyro_states = {}  # the sfm pipeline's gyro_state -> frames
    sfm_codes = {"initialising": 0, "tracking": 1, "lost": 2}
    try:
        with open(os.path.join(logs, "results.jsonl")) as f:
            for line in f:
                r = json.loads(line)
                if r.get("type") != "frame":
                    continue
                fp = (r.get("tags") or {}).get("field_pose")
                if isinstance(fp, dict):
                    logged[r["capture_us"]] = fp["T_field_robot"]["t"]
                sfm = r.get("sfm")
                if isinstance(sfm, dict) and sfm.get("state") in sfm_codes:
                    logged_sfm[r["capture_us"]] = (sfm_codes[sfm["state"]], sfm.get("landmarks"))
                if isinstance(sfm, dict):
                    gyro_states[sfm.get("gyro_state")] = gyro_states.get(sfm.get("gyro_state"), 0) + 1
    except (OSError, ValueError):
        pass
    matched, mismatched = 0, []
    for s in poses:
        t = logged.get(local_of.get(s["ts"]))
        if t is not None:
            if all(abs(a - b) < 1e-4 for a, b in zip(s["value"][:3], t)):
                matched += 1
            else:
                mismatched.append((s["value"][:3], t))
    check("daemon: NT4 robot poses equal the poses in results.jsonl for the same capture",
          matched > 10 and not mismatched, "%d matched, %d logged poses, mismatches %s" % (
              matched, len(logged), mismatched[:2]))
    # The sfm pipeline's state and map size, by value: each NT4 frame's against the daemon's log for the same
    # capture. The map must have tracked at some point (state 1 with landmarks) for the check to mean anything.
    sfm_seen = {}
    for name, slot in ((f"/fovea/{CAM}/sfm_state", 0), (f"/fovea/{CAM}/sfm_map_points", 1)):
        for s in samples(name):
            if s["ts"] in local_of:
                sfm_seen.setdefault(local_of[s["ts"]], [None, None])[slot] = s["value"]
    sfm_matched, sfm_mismatched, tracked = 0, [], 0
    for capture, (state, points) in sfm_seen.items():
        want = logged_sfm.get(capture)
        if want is None or state is None or points is None:
            continue
        if (state, points) == want:
            sfm_matched += 1
            tracked += 1 if state == 1 and points > 0 else 0
        else:
            sfm_mismatched.append(((state, points), want))
    check("daemon: NT4 sfm_state and sfm_map_points equal the sfm results in results.jsonl for the same capture",
          sfm_matched > 10 and tracked > 0 and not sfm_mismatched,
          "%d matched (%d tracking with a map), %d logged, mismatches %s" % (
              sfm_matched, tracked, len(logged_sfm), sfm_mismatched[:2]))
    # The sim camera's frames are stamped in the daemon's clock when due, as a device's are: the latency robot code
    # reads is the pipeline's, and the robot's heading (ntcore-ts-client's 90 deg, every 100 ms) reaches the sfm
    # pipeline with a usable age. That heading is wrong for the simulated robot, which turns: the check must
    # distrust it.
    tl = [s["value"] for s in samples(f"/limelight-{CAM}/tl")]
    check("daemon: Limelight tl is the pipeline's latency (0-1000 ms)", bool(tl) and all(0 < v < 1000 for v in tl),
          "%d values, %.1f-%.1f ms" % (len(tl), min(tl), max(tl)) if tl else "none")
    given = sum(n for state, n in gyro_states.items() if state in ("used", "unchecked", "distrusted"))
    check("daemon: the sfm pipeline got the robot's heading over NT4 and distrusted the wrong one",
          given > 10 and gyro_states.get("distrusted", 0) > 0, "gyro_state per frame: %s" % gyro_states)
    robot = [s["value"] for s in samples(f"/fovea/{CAM}/sfm_robot_pose")]
    check("daemon: sfm_robot_pose is empty or one pose of 7 finite numbers",
          bool(robot) and all(len(v) in (0, 7) and all(isinstance(x, (int, float)) and math.isfinite(x) for x in v) for v in robot),
          "%d values, %d with a pose" % (len(robot), sum(1 for v in robot if len(v) == 7)))


def record_phase(args, w):
    """fovea record writes the robot's heading from NT4 into frames.csv (after daemon_phase: the frames are cached)."""
    port = free_port()
    server, _ = start_server(port, 777_000_000, w("s4.json"), 20)
    ts_env = dict(os.environ, NODE_PATH=args.node_modules)
    rate = 45.0
    ts_client = subprocess.Popen(["node", os.path.join(HERE, "ts_client.js"), "--port", str(port), "--seconds", "9",
                                  "--out", w("ts4.json"), "--yaw-rate", str(rate)], env=ts_env,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(1.0)
    out = w("record")
    if os.path.isdir(out):
        shutil.rmtree(out)
    rec = subprocess.run([args.fovea, "record", "--board", w("daemon-board.json"), "--camera", CAM, "--nt4",
                          "127.0.0.1:%d" % port, "--frames", "60", "--out", out], stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True, timeout=120)
    ts_client.wait(timeout=60)
    server.send_signal(signal.SIGTERM)
    server.wait(timeout=10)
    heading_line = [l for l in rec.stdout.splitlines() if l.startswith("robot heading on")]
    check("fovea record of the sim camera with NT4 exited 0 and counted its headings",
          rec.returncode == 0 and bool(heading_line), heading_line[0] if heading_line else rec.stdout.strip()[-300:])
    ts4 = load(w("ts4.json"))
    t0 = ts4.get("yaw_start_local_us")
    rows = []
    try:
        with open(os.path.join(out, "frames.csv")) as f:
            header = f.readline().strip().split(",")
            for line in f:
                cells = dict(zip(header, line.strip().split(",")))
                rows.append((int(cells["capture_us"]), float(cells["robot_yaw_deg"]) if cells.get("robot_yaw_deg") else None))
    except (OSError, ValueError, KeyError) as e:
        rows = []
        header = [str(e)]
    with_yaw = [(c, y) for c, y in rows if y is not None]
    # (ntcore-ts-client stamps its first values before its own time sync, ~1 s into its clock: fovea waits for two
    # samples near its own clock before the first frame)
    check("fovea record: robot_yaw_deg on at least 90 % of the frames", len(rows) == 60 and len(with_yaw) >= 54,
          "%d of %d frames, header %s" % (len(with_yaw), len(rows), ",".join(header)))
    # The robot's heading at each capture (same CLOCK_MONOTONIC): the newest sample's yaw carried at the rate of
    # the last two (fovea does not use the rate field). Without that a frame would be up to one 20 ms loop behind
    # (0.9 deg) plus the network's delay.
    errors = [abs(y - (90 + rate * (c - t0) / 1e6)) for c, y in with_yaw] if t0 is not None else []
    errors.sort()
    check("fovea record: each heading is the robot's at the frame's capture within 0.5 deg (45 deg/s)",
          bool(errors) and errors[-1] <= 0.5,
          "median %.3f deg, max %.3f deg over %d frames" % (errors[len(errors) // 2], errors[-1], len(errors))
          if errors else "no headings (ts client start %s)" % t0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--tests", required=True, help="the fovea_fw_tests binary")
    ap.add_argument("--node-modules", required=True, help="node_modules holding ntcore-ts-client@3.1.3")
    ap.add_argument("--seconds", type=float, default=12.0)
    ap.add_argument("--workdir", default="/tmp/fovea-nt4-interop")
    ap.add_argument("--fovea", help="the fovea binary: also run the daemon phase (fovea run on host-sim)")
    args = ap.parse_args()
    os.makedirs(args.workdir, exist_ok=True)
    w = lambda n: os.path.join(args.workdir, n)
    for n in ("s1.json", "s2.json", "pub.json", "ts.json"):
        if os.path.exists(w(n)):
            os.remove(w(n))
    total = args.seconds
    kill_at = total * 0.45
    port = free_port()
    offset1 = 123_456_789
    t0 = time.monotonic()
    server, _ = start_server(port, offset1, w("s1.json"), total + 5)
    env = dict(os.environ, FOVEA_NT4_PORT=str(port), FOVEA_NT4_SECONDS=str(total), FOVEA_NT4_OUT=w("pub.json"))
    publisher = subprocess.Popen([args.tests, "[.nt4interop]"], env=env, stdout=subprocess.DEVNULL)
    ts_env = dict(os.environ, NODE_PATH=args.node_modules)
    ts_client = subprocess.Popen(["node", os.path.join(HERE, "ts_client.js"), "--port", str(port), "--seconds",
                                  str(total - 0.5), "--out", w("ts.json")], env=ts_env, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL)
    time.sleep(max(0.0, kill_at - (time.monotonic() - t0)))
    server.send_signal(signal.SIGKILL)
    server.wait()
    kill_local_us = time.monotonic_ns() // 1000
    time.sleep(0.5)
    # The new server's clock reads 1 s now, the way a rebooted roboRIO's would.
    offset2 = 1_000_000 - time.monotonic_ns() // 1000
    server2, restart_t = start_server(port, offset2, w("s2.json"), total + 5)
    restart_local_us = time.monotonic_ns() // 1000
    publisher.wait(timeout=total + 30)
    ts_client.wait(timeout=total + 30)
    time.sleep(0.4)  # the server's last stats write
    server2.send_signal(signal.SIGTERM)
    server2.wait(timeout=10)

    s1, s2, pub, ts = load(w("s1.json")), load(w("s2.json")), load(w("pub.json")), load(w("ts.json"))
    clients1 = s1.get("clients", {})
    check("fovea negotiated 4.1", clients1.get("fovea-interop", {}).get("subprotocol") == "v4.1.networktables.first.wpi.edu")
    ts_names = [n for n in clients1 if n.startswith("ntcore-ts-")]
    check("ntcore-ts-client got 4.0", bool(ts_names) and clients1[ts_names[0]]["subprotocol"] == "networktables.first.wpi.edu")
    topics = s1.get("topics", {})
    missing = [n for n in EXPECTED if n not in topics]
    wrong = [n for n in EXPECTED if n in topics and topics[n]["type"] != EXPECTED[n]]
    check("every expected topic announced with its type", not missing and not wrong,
          "missing %s wrong %s" % (missing[:5], wrong[:5]) if missing or wrong else "%d topics" % len(EXPECTED))
    bad = [n for n, t in topics.items() if t["bad_type"]]
    silent = [n for n in EXPECTED if n in topics and topics[n]["count"] == 0]
    check("every value has its topic's wire type and every topic has values", not bad and not silent,
          "bad %s silent %s" % (bad[:5], silent[:5]))
    e1, e2 = s1.get("sync_error_max_us"), s2.get("sync_error_max_us")
    check("timestamps in the server's time base within 1 ms (first server)", e1 is not None and e1 <= 1000,
          "max |error| %s us over %s values" % (e1, s1.get("sync_error_samples")))
    check("timestamps within 1 ms after the restart with a new clock", e2 is not None and e2 <= 1000,
          "max |error| %s us over %s values, clock offset changed by %.1f s" % (
              e2, s2.get("sync_error_samples"), (offset2 - offset1) / 1e6))
    first = s2.get("first_fovea_value_s")
    check("values flow again within 2 s of the restart", first is not None and first <= 2.0,
          "first fovea value %.3f s after the new server listened" % first if first is not None else "none")
    schemas = s1.get("schemas", {})
    check("PhotonVision schema topics: MD5 of each text is its UUID", len(schemas) == 10 and all(schemas.values()),
          "%d schemas" % len(schemas))
    ph = s1.get("photon", {})
    check("rawBytes decode as PhotonPipelineResult and match the scalar topics",
          ph.get("decoded", 0) > 0 and not ph.get("errors") and not ph.get("mismatch") and ph.get("checks", 0) > 0,
          "decoded %s, cross-checked %s, errors %s, mismatches %s, last %s" % (
              ph.get("decoded"), ph.get("checks"), ph.get("errors"), ph.get("mismatch"), ph.get("last")))

    tsp1, tsp2 = s1.get("tsp", {}), s2.get("tsp", {})
    since = ph.get("last", {}).get("since_pong_us")
    check("fovea's TSP client is answered by the TimeSyncServer and stamps the packed results with it",
          tsp1.get("pings", 0) >= 5 and tsp2.get("pings", 0) >= 1 and not tsp1.get("bad") and since is not None
          and 0 <= since <= 1_500_000 and ph.get("capture_vs_nt_max_us", 10**9) <= 1000,
          "TSP pings %s + %s after the restart, last timeSinceLastPong %s us, packed capture vs NT4 timestamp "
          "within %s us" % (tsp1.get("pings"), tsp2.get("pings"), since, ph.get("capture_vs_nt_max_us")))

    # What the third-party client saw.
    seen = ts.get("topics", {})
    ts_expected = [n for n in EXPECTED if n.startswith(("/fovea/", "/limelight-"))] + [
        f"/photonvision/{CAM}/{n}" for n in ("heartbeat", "latencyMillis", "hasTarget", "targetYaw", "targetPitch",
                                             "targetPose")] + ["/photonvision/version"]
    ts_missing = [n for n in ts_expected if n not in seen]
    ts_wrong = [n for n in ts_expected if n in seen and seen[n]["type"] != EXPECTED[n]]
    check("ntcore-ts-client saw fovea's topics with the right types", not ts_missing and not ts_wrong and
          not ts.get("errors"), "missing %s wrong %s errors %s" % (ts_missing[:5], ts_wrong[:5], ts.get("errors")))

    def samples(name):
        return seen.get(name, {}).get("samples", [])

    # Values agree across sets for the same frame (same timestamp): rx == robot_pose[0] == robot_pose2d[0].
    pose = {s["ts"]: s["value"] for s in samples(f"/fovea/{CAM}/robot_pose")}
    agree = 0
    disagree = []
    for s in samples(f"/fovea/{CAM}/rx"):
        p = pose.get(s["ts"])
        if p is not None:
            if abs(p[0] - s["value"]) < 1e-9:
                agree += 1
            else:
                disagree.append((s["value"], p[0]))
    # Limelight values are stamped when the result was ready (capture + 5 ms), x from the same frame.
    bp = {s["ts"] - 5000: s["value"] for s in samples(f"/limelight-{CAM}/botpose_wpiblue")}
    for s in samples(f"/fovea/{CAM}/rx"):
        b = bp.get(s["ts"])
        if b is not None:
            if abs(b[0] - s["value"]) < 1e-9 and len(b) == 11 + 7 * 2 and b[7] == 2:
                agree += 1
            else:
                disagree.append(("botpose", b[:8], s["value"]))
    check("values consistent across fovea, seed and Limelight topics", agree > 20 and not disagree,
          "%d frames agree, %s" % (agree, disagree[:3]))
    # Timestamps as the third-party client received them. capture_local_us carries the capture time in fovea's
    # CLOCK_MONOTONIC, so its NT timestamp must be exactly that plus the server's clock offset (within 1 ms);
    # the phase (first or restarted server) is the offset that fits.
    errs = []
    for s in samples(f"/fovea/{CAM}/capture_local_us"):
        if s["ts"]:
            errs.append(min((s["ts"] - (s["value"] + o) for o in (offset1, offset2)), key=abs))
    worst = max((abs(e) for e in errs), default=None)
    check("ntcore-ts-client sees capture times in the server's time base within 1 ms", worst is not None and worst <= 1000,
          "max |error| %s us over %d values" % (worst, len(errs)))
    # And never from the future: arrival (in server time) minus timestamp is >= 0; the median is reported.
    ages = []
    for s in samples(f"/fovea/{CAM}/heartbeat"):
        if s["ts"]:
            ages.append(min((s["local_us"] + o - s["ts"] for o in (offset1, offset2)), key=abs))
    ages.sort()
    check("ntcore-ts-client timestamps are never ahead of the server clock", bool(ages) and ages[0] >= 0,
          "arrival - timestamp: min %.1f ms, median %.1f ms over %d values (5 ms processing + two hops + Node)" % (
              ages[0] / 1e3, ages[len(ages) // 2] / 1e3, len(ages)) if ages else "no samples")
    after = [s for s in samples(f"/fovea/{CAM}/heartbeat") if s["local_us"] > restart_local_us]
    check("ntcore-ts-client receives fovea's values after the server restart", len(after) > 10,
          "%d heartbeats after the restart, first %.2f s after it" % (
              len(after), (after[0]["local_us"] - restart_local_us) / 1e6) if after else "none")
    check("fovea read robot_orientation_set published by ntcore-ts-client",
          pub.get("orientation_valid") and pub.get("orientation", [None])[0] == 90.0, "orientation %s" % pub.get("orientation"))
    check("fovea reconnected once and kept publishing", pub.get("connections") == 2 and pub.get("values_sent", 0) > 0,
          "connections %s, values sent %s, frames %s, p99 enqueue-to-wire %s us" % (
              pub.get("connections"), pub.get("values_sent"), pub.get("frames_sent"), pub.get("latency_p99_us")))
    if args.fovea:
        daemon_phase(args, w)
        record_phase(args, w)
    passed = sum(results)
    print("%d passed, %d failed" % (passed, len(results) - passed))
    return 0 if passed == len(results) else 1


if __name__ == "__main__":
    sys.exit(main())

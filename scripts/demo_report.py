#!/usr/bin/env python3
"""The demo's closing table, and the seed's CSV pose log, from each camera's results.jsonl and score.json.

  scripts/demo_report.py OUT_DIR CAMERA [CAMERA ...]

Reads OUT_DIR/<camera>/results.jsonl and OUT_DIR/<camera>/score.json (written by `fovea replay` and
`fovea score --json`), prints one row per camera, and writes OUT_DIR/poses.csv (camera,x,y,theta,fps,time: the
seed's log, one line per frame with a tag field pose).
"""
import json
import math
import os
import sys


def read_jsonl(path):
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]


def get(d, *keys):
    for k in keys:
        if not isinstance(d, dict) or k not in d or d[k] is None:
            return None
        d = d[k]
    return d


def fmt(value, spec, unit=""):
    return "-" if value is None else format(value, spec) + unit


def yaw_of(q):
    w, x, y, z = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    out, cameras = sys.argv[1], sys.argv[2:]
    header = ("camera", "frames", "fps", "lat p50", "lat p99", "pose err", "pose frames", "notes found",
              "note err")
    rows, csv, streaming = [], ["camera,x,y,theta,fps,time"], []
    for cam in cameras:
        lines = read_jsonl(os.path.join(out, cam, "results.jsonl"))
        with open(os.path.join(out, cam, "score.json")) as f:
            score = json.load(f)
        summary = next((l for l in lines if l.get("type") == "summary"), {})
        fps = summary.get("fps")
        for l in lines:
            pose = get(l, "tags", "field_pose", "T_field_robot")
            if l.get("type") == "frame" and pose:
                csv.append(f"{cam},{pose['t'][0]:.4f},{pose['t'][1]:.4f},{yaw_of(pose['q']):.5f},"
                           f"{fps or 0:.1f},{l['capture_us'] * 1e-6:.6f}")
        tags = get(score, "pipelines", "tags", "metrics") or {}
        notes = get(score, "pipelines", "notes", "metrics") or {}
        sfm = get(score, "pipelines", "sfm", "metrics") or {}
        fp = tags.get("field_pose") or {}
        rows.append((
            cam, str(summary.get("frames", "-")), fmt(fps, ".1f"),
            fmt(get(summary, "latency_us", "median") and summary["latency_us"]["median"] / 1000, ".1f", " ms"),
            fmt(get(summary, "latency_us", "p99") and summary["latency_us"]["p99"] / 1000, ".1f", " ms"),
            fmt(fp.get("median_translation_m") and fp["median_translation_m"] * 100, ".1f", " cm"),
            f"{fp.get('frames', 0)}/{fp.get('frames_expecting', '-')}",
            f"{notes.get('matched', '-')}/{notes.get('expected', '-')}" if notes else "-",
            fmt(get(notes, "position_error", "median_pct_of_distance"), ".2f", " %"),
        ))
        if sfm:  # a streaming SfM pipeline ran on this camera
            streaming.append(f"sfm (streaming, {cam}): {sfm.get('frames_with_pose', '-')}/{sfm.get('frames', '-')} "
                             f"frames with a pose, {sfm.get('keyframes')} keyframes, ATE "
                             f"{fmt(sfm.get('ate_rmse_m') and sfm['ate_rmse_m'] * 100, '.1f', ' cm')} "
                             f"(RMSE after a Sim(3) per map; {sfm.get('maps', '-')} map(s))")
    widths = [max(len(r[i]) for r in rows + [header]) for i in range(len(header))]
    for r in [header] + rows:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths)))
    print("pose err: median robot translation error of the tag pipeline's field poses against the truth "
          "(pose frames: frames with a pose / frames where a tag was fully in view); note err: median, "
          "percent of the distance")
    for line in streaming:
        print(line)
    with open(os.path.join(out, "poses.csv"), "w") as f:
        f.write("\n".join(csv) + "\n")
    sfm_score = os.path.join(out, "sfm", "score.json")
    if os.path.exists(sfm_score):  # the offline mapper's run (scripts/demo)
        with open(sfm_score) as f:
            s = json.load(f)
        print(f"sfm (offline, front camera, every third frame): {s['registered']}/{s['images']} registered, "
              f"{s['correct']} correct, ATE {s['ate_rmse'] * 1000:.1f} mm = {s['ate_fraction'] * 100:.3f} % of the "
              f"path's radius, rotation error mean {s['rotation_mean_deg']:.3f} deg, reprojection RMSE "
              f"{s['reprojection_rmse_px']:.2f} px, {s['points']} points")


if __name__ == "__main__":
    main()

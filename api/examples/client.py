#!/usr/bin/env python3
"""A short sphonic client: submit a scene, stream its probes, download the run, read it.

    pip install mcap zstandard numpy websockets
    sphonic serve &                      # http://127.0.0.1:8080
    python3 api/examples/client.py lumped-open-tube
    python3 api/examples/client.py my-scene.toml --server http://host:8080 --token T

SCENE is a scene file (TOML, or JSON by extension) or the name of a bundled scene (the
server lists them at GET /v1/scenes). The script prints the live samples as they arrive,
saves the run file, reads it back with the `mcap` package into numpy arrays, and checks
that the streamed samples equal the recorded ones (exit status 1 if not).
"""

import argparse
import json
import sys
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from websockets.sync.client import connect


def call(server, path, token, method="GET", body=None, content_type=None):
    """One HTTP request; returns (status, headers, bytes). Problems are raised as SystemExit."""
    request = urllib.request.Request(server + path, data=body, method=method)
    if token:
        request.add_header("Authorization", f"Bearer {token}")
    if content_type:
        request.add_header("Content-Type", content_type)
    try:
        with urllib.request.urlopen(request) as response:
            return response.status, response.headers, response.read()
    except urllib.error.HTTPError as e:
        problem = e.read().decode("utf-8", "replace")
        try:
            p = json.loads(problem)
            lines = [f"{p['status']} {p['title']}: {p['detail']}"]
            lines += [f"  - {x['path'] or '(scene)'}: {x['message']}" for x in p.get("errors", [])]
            problem = "\n".join(lines)
        except (ValueError, KeyError):
            pass
        raise SystemExit(f"{method} {path} failed: {problem}")


def scene_text(server, token, scene):
    path = Path(scene)
    if path.exists():
        kind = "application/json" if path.suffix == ".json" else "application/toml"
        return path.read_bytes(), kind
    _, _, body = call(server, "/v1/scenes", token)
    for s in json.loads(body)["scenes"]:
        if s["name"] == scene:
            return s["source"].encode(), "application/toml"
    raise SystemExit(f"{scene}: no such file, and the server bundles no scene of that name")


def stream(server, token, run_id, quiet):
    """Every sample message of the run, in order, and the final status message."""
    url = server.replace("http", "ws", 1) + f"/v1/runs/{run_id}/probes"
    headers = {"Authorization": f"Bearer {token}"} if token else None
    samples, status = [], None
    with connect(url, additional_headers=headers, max_size=None) as ws:
        for text in ws:
            m = json.loads(text)
            if m["type"] == "sample":
                samples.append(m)
                if not quiet and m["seq"] % 2000 == 0:
                    values = ", ".join(f"{k} {v['pressure']:+.4e} Pa" for k, v in m["probes"].items())
                    print(f"  seq {m['seq']:>7}  t = {m['t']:.6f} s  {values}")
            elif m["type"] == "lagged":
                print(f"  (fell behind: skipped {m['skipped']} samples)")
            elif m["type"] == "status":
                status = m
    return samples, status


def read_run(path):
    """Probe series from a run file: {probe: {"t": array, "pressure": array}}."""
    series = {}
    with open(path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages():
            if channel.topic.startswith("/probes/"):
                m = json.loads(message.data)
                s = series.setdefault(channel.topic[len("/probes/"):], {"t": [], "pressure": []})
                s["t"].append(m["t"])
                s["pressure"].append(m["pressure"])
    return {k: {q: np.array(v) for q, v in s.items()} for k, s in series.items()}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("scene")
    ap.add_argument("--server", default="http://127.0.0.1:8080")
    ap.add_argument("--token")
    ap.add_argument("--out", help="run file to write [default: <run id>.mcap]")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args()
    server = args.server.rstrip("/")

    body, kind = scene_text(server, args.token, args.scene)
    _, headers, resp = call(server, "/v1/runs", args.token, "POST", body, kind)
    run = json.loads(resp)
    print(f"submitted {run['scene']} as run {run['id']} ({run['state']}, {headers['Location']})")

    samples, status = stream(server, args.token, run["id"], args.quiet)
    if status is None:
        raise SystemExit("the stream closed without a final status")
    print(f"run ended {status['state']}: streamed {len(samples)} samples")

    out = Path(args.out or f"{run['id']}.mcap")
    _, _, data = call(server, f"/v1/runs/{run['id']}/result.mcap", args.token)
    out.write_bytes(data)
    series = read_run(out)
    for name, s in series.items():
        p = s["pressure"]
        rms = float(np.sqrt(np.mean(p**2))) if len(p) else float("nan")
        print(f"  {name}: {len(p)} samples, peak {np.max(np.abs(p)):.4e} Pa, rms {rms:.4e} Pa")
    print(f"saved {out} ({len(data)} bytes)")

    mismatches = 0
    for name, s in series.items():
        streamed = np.array([m["probes"][name]["pressure"] for m in samples if name in m["probes"]])
        if len(streamed) != len(s["pressure"]) or not np.array_equal(streamed, s["pressure"]):
            mismatches += 1
            print(f"  {name}: streamed {len(streamed)} samples differ from the {len(s['pressure'])} recorded")
    if status["state"] != "succeeded" or mismatches:
        sys.exit(1)
    print("streamed samples equal the recorded ones")


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""What relaying a probe stream through an API node costs, against reading the worker.

One API node (`serve --workers none`) and one worker on a PostgreSQL store. Each repeat
runs a long SPH scene; once it has recorded a backlog, two clients read the same frames,
one straight from the worker's API and one through the API node's relay, one after the
other in alternating order: time to the first sample and frames per second over the first
FRAMES frames (replayed from the worker's live log, so the solver does not pace them).
Prints each pair and the median ratio relayed/direct.

Usage: tests/scale/relay_cost.py --database postgres://... [--repeats 5]
"""
import argparse
import json
import os
import re
import statistics
import time

import scale  # the process and HTTP helpers beside this file
from websockets.sync.client import connect

FRAMES = 1500


def read(base, run_id, frames):
    t0 = time.perf_counter()
    first = None
    n = 0
    with connect(f"{base.replace('http://', 'ws://')}/v1/runs/{run_id}/probes",
                 additional_headers={"Authorization": f"Bearer {scale.TOKEN}"},
                 max_size=None) as ws:
        for m in ws:
            if not m.startswith('{"type":"sample"'):
                continue
            if first is None:
                first = time.perf_counter() - t0
            n += 1
            if n == frames:
                elapsed = time.perf_counter() - t0
                break
    return first, frames / elapsed


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sphonic", default=os.path.join(scale.ROOT, "target/release/sphonic"))
    ap.add_argument("--database", default=os.environ.get("SPHONIC_TEST_DATABASE"))
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    url = scale.fresh_schema(args.database)
    import tempfile
    data = tempfile.mkdtemp(prefix="sphonic-relay-")
    bin_ = os.path.abspath(args.sphonic)
    common = ["--database", url, "--data", data, "--lease", "5", "--bind", "127.0.0.1:0"]
    api = scale.Proc("api", [bin_, "serve", "--workers", "none", *common], data)
    worker = scale.Proc("worker", [bin_, "worker", "--gpu", *common], data)
    scene = open(os.path.join(scale.ROOT, "scenes", "sph-piston-1d.toml")).read()
    scene = re.sub(r"(?m)^duration = .*$", "duration = 1.0", scene)
    ratios = []
    try:
        for k in range(args.repeats):
            run = scale.http(api.url, "/v1/runs", "POST", scene.encode(), "application/toml")["id"]
            while True:
                r = scale.http(api.url, f"/v1/runs/{run}")
                if r["state"] == "running" and (r["progress"] or {}).get("steps", 0) > 0:
                    break
                time.sleep(0.05)
            # A backlog of more than FRAMES frames, so that the solver does not pace the reads.
            while True:
                steps = (scale.http(api.url, f"/v1/runs/{run}")["progress"] or {}).get("steps", 0)
                if steps >= 2 * FRAMES:
                    break
                time.sleep(0.1)
            order = ["direct", "relayed"] if k % 2 == 0 else ["relayed", "direct"]
            got = {}
            for how in order:
                got[how] = read(worker.url if how == "direct" else api.url, run, FRAMES)
            ratio = got["relayed"][1] / got["direct"][1]
            ratios.append(ratio)
            print(f"repeat {k}: direct {got['direct'][1]:8.0f} frames/s (first after "
                  f"{got['direct'][0] * 1e3:5.1f} ms), relayed {got['relayed'][1]:8.0f} frames/s "
                  f"(first after {got['relayed'][0] * 1e3:5.1f} ms), ratio {ratio:.2f}", flush=True)
            req = scale.urllib.request.Request(f"{api.url}/v1/runs/{run}/cancel", method="POST")
            req.add_header("Authorization", f"Bearer {scale.TOKEN}")
            try:
                scale.urllib.request.urlopen(req).read()
            except scale.urllib.error.HTTPError as e:
                if e.code != 409:  # 409: it had ended already
                    raise
            while scale.http(api.url, f"/v1/runs/{run}")["state"] == "running":
                time.sleep(0.05)
        print(f"relayed / direct frames per second: median {statistics.median(ratios):.2f} "
              f"over {len(ratios)} runs")
    finally:
        api.stop()
        worker.stop()


if __name__ == "__main__":
    main()

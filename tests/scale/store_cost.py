#!/usr/bin/env python3
"""What a bucket costs a run: the same scene on two `sphonic serve` processes, one keeping
its run files in its data folder, one uploading them to --store, submitted in turn.

For each run: the time from submission until the run reads `succeeded` (its file is then
in the bucket: a run is recorded ended only after its upload completed), and the solver's
own wall time (the summary's). Prints the medians and their ratio, and the file size.

Usage: eval "$(scripts/s3-up /tmp/s3)"; tests/scale/store_cost.py [--repeats 5]
       [--duration 0.05] [--store s3://sphonic/cost]
"""
import argparse
import json
import os
import re
import statistics
import subprocess
import tempfile
import time
import urllib.request

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def http(base, path, method="GET", body=None, ctype=None):
    req = urllib.request.Request(base + path, data=body, method=method)
    if ctype:
        req.add_header("Content-Type", ctype)
    with urllib.request.urlopen(req, timeout=60) as r:
        return json.loads(r.read())


def start(bin_, data, extra):
    p = subprocess.Popen([bin_, "serve", "--bind", "127.0.0.1:0", "--data", data, *extra],
                         stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    url = re.search(r"(http://[0-9.:]+)", p.stdout.readline()).group(1)
    return p, url


def one(url, scene):
    t0 = time.perf_counter()
    rid = http(url, "/v1/runs", "POST", scene.encode(), "application/toml")["id"]
    while True:
        r = http(url, f"/v1/runs/{rid}")
        if r["state"] not in ("queued", "running"):
            break
        time.sleep(0.01)
    total = time.perf_counter() - t0
    if r["state"] != "succeeded":
        raise SystemExit(f"run {rid} ended {r['state']}: {r.get('error')}")
    size = len(urllib.request.urlopen(f"{url}/v1/runs/{rid}/result.mcap", timeout=60).read())
    return total, r["summary"]["wall_seconds"], size


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sphonic", default=os.path.join(ROOT, "target/release/sphonic"))
    ap.add_argument("--store", default=(os.environ.get("SPHONIC_TEST_STORE", "").rstrip("/")
                                        + "/cost") if os.environ.get("SPHONIC_TEST_STORE") else None)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--duration", type=float, default=0.05)
    ap.add_argument("--part-size", default="5M")
    args = ap.parse_args()
    if not args.store:
        raise SystemExit("give --store s3://bucket/prefix (or SPHONIC_TEST_STORE)")
    scene = open(os.path.join(ROOT, "scenes", "sph-piston-1d.toml")).read()
    scene = re.sub(r"(?m)^duration = .*$", f"duration = {args.duration}", scene)
    d = tempfile.mkdtemp(prefix="sphonic-store-cost-")
    local, lurl = start(args.sphonic, os.path.join(d, "local"), [])
    bucket, burl = start(args.sphonic, os.path.join(d, "bucket"),
                         ["--store", f"{args.store}/{int(time.time() * 1000)}",
                          "--store-part-size", args.part_size])
    res = {"local": [], "bucket": []}
    try:
        one(lurl, scene), one(burl, scene)  # warm-up (the first run compiles nothing, but
        # pages in the binary and opens the connections)
        for i in range(args.repeats):
            order = [("local", lurl), ("bucket", burl)]
            if i % 2:
                order.reverse()
            for name, url in order:
                res[name].append(one(url, scene))
    finally:
        for p in (local, bucket):
            p.terminate()
            p.wait()
    med = {k: (statistics.median(t for t, _, _ in v), statistics.median(w for _, w, _ in v))
           for k, v in res.items()}
    size = res["bucket"][0][2]
    print(f"sph-piston-1d, duration {args.duration} s, run file {size} B, {args.repeats} runs "
          f"each, taking turns:")
    for k in ("local", "bucket"):
        ts = ", ".join(f"{t:.3f}" for t, _, _ in res[k])
        print(f"  {k:6}: submit to succeeded median {med[k][0]:.3f} s (runs {ts}); solver "
              f"wall median {med[k][1]:.3f} s")
    print(f"  bucket / local: submit to succeeded {med['bucket'][0] / med['local'][0]:.3f}, "
          f"solver wall {med['bucket'][1] / med['local'][1]:.3f}; the upload at the end "
          f"adds {med['bucket'][0] - med['local'][0] - (med['bucket'][1] - med['local'][1]):+.3f} s")


if __name__ == "__main__":
    main()

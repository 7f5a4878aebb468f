#!/usr/bin/env python3
"""The scale-out test: two API nodes and three worker processes on one PostgreSQL store.

What it does (issue 21's "must show"):
  - starts API nodes A and B (`sphonic serve --workers none --database URL`) and workers
    W1 (GPU + 1 CPU), W2 (GPU + 1 CPU), W3 (2 CPU), all with a one-second lease, sharing one
    run folder;
  - submits 30 mixed runs to A (lumped, FDTD and SPH scenes; one longer SPH run, L, of
    0.2 s simulated: several seconds of solver time);
  - a WebSocket client on B follows L from frame 0, and, when L ends interrupted, its retry;
  - once L has run a while (1 s; 2.5 s with a bucket), reads L's file so far from B (which
    asks the worker recording it) and checks it is a prefix MCAP readers take, then kill -9
    the worker holding it, then kill -9 A;
  - waits on B until every run has ended, then checks: every run succeeded, or was
    interrupted and its retry succeeded; every succeeded run's file downloads from B and
    opens in Python's mcap reader with all its probe messages; the client got every frame
    of L's retry, in order, none missing, as many as the retry's file holds.
Prints the counts. Exit 1 on a failed check.

With --store s3://bucket/prefix (or SPHONIC_TEST_STORE; the AWS_* variables reach the
server, as scripts/s3-up sets them) the run files go to a bucket and every process has a data
folder of its own (nothing is shared but the database and the bucket). Then it also checks
that the killed run L's file, uploaded in parts while L ran and completed and repaired by
another node, downloads from B and opens in Python's mcap reader.

Usage: tests/scale/scale.py --sphonic target/release/sphonic --database postgres://...
       [--store s3://bucket/prefix]
The database's `scale` schema is dropped and made afresh (psql from Debian's PostgreSQL).
"""
import argparse
import glob
import io
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.request

from mcap.reader import make_reader
from websockets.sync.client import connect

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
TOKEN = "scale-test-token"
MIX = ["sph-piston-1d", "lumped-sine-linear", "fdtd-pulse-2d", "sph-sod-1d", "lumped-triangle",
       "fdtd-free-field-2d", "sph-helium-1d", "lumped-solitons"]
failures = []


def check(ok, what):
    print(("ok   " if ok else "FAIL ") + what, flush=True)
    if not ok:
        failures.append(what)


def psql():
    found = sorted(glob.glob("/usr/lib/postgresql/*/bin/psql")) or [shutil.which("psql")]
    return found[-1]


def fresh_schema(url):
    subprocess.run([psql(), url, "-q", "-c", "SET client_min_messages = warning",
                    "-c", "DROP SCHEMA IF EXISTS scale CASCADE", "-c", "CREATE SCHEMA scale"],
                   check=True)
    sep = "&" if "?" in url else "?"
    return f"{url}{sep}options=-c%20search_path%3Dscale"


def holder(url, run_id):
    out = subprocess.run([psql(), url, "-At", "-c", f"SELECT worker FROM runs WHERE id = '{run_id}'"],
                         check=True, capture_output=True, text=True).stdout.strip()
    return out


class Proc:
    def __init__(self, name, args, data):
        self.name = name
        self.log = open(os.path.join(data, f"{name}.log"), "w")
        self.p = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=self.log, text=True,
                                  env=dict(os.environ, SPHONIC_LOG="info", SPHONIC_TOKEN=TOKEN))
        line = self.p.stdout.readline()
        m = re.search(r"(http://[0-9.:]+)", line)
        if not m:
            raise SystemExit(f"{name} did not start: {line!r}")
        self.url = m.group(1)
        threading.Thread(target=self.p.stdout.read, daemon=True).start()

    def kill9(self):
        self.p.send_signal(signal.SIGKILL)
        self.p.wait()

    def stop(self):
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGTERM)
            try:
                self.p.wait(30)
            except subprocess.TimeoutExpired:
                self.p.kill()


def http(base, path, method="GET", body=None, ctype=None):
    req = urllib.request.Request(base + path, data=body, method=method)
    req.add_header("Authorization", f"Bearer {TOKEN}")
    if ctype:
        req.add_header("Content-Type", ctype)
    with urllib.request.urlopen(req, timeout=30) as r:
        data = r.read()
        return json.loads(data) if r.headers.get_content_type() == "application/json" else data


def running_file(base, run_id, range_=None):
    """GET result.mcap of a running run: (status, X-Sphonic-Complete, body)."""
    req = urllib.request.Request(f"{base}/v1/runs/{run_id}/result.mcap")
    req.add_header("Authorization", f"Bearer {TOKEN}")
    if range_:
        req.add_header("Range", range_)
    try:
        with urllib.request.urlopen(req, timeout=30) as r:
            return r.status, r.headers.get("X-Sphonic-Complete"), r.read()
    except urllib.error.HTTPError as e:
        return e.code, None, e.read()


def prefix_messages(blob):
    """Messages in a file cut after a closed chunk (no summary, no footer), as a stream
    reader sees them."""
    from mcap.exceptions import EndOfFile
    from mcap.records import Message
    from mcap.stream_reader import StreamReader
    n = 0
    try:
        for record in StreamReader(io.BytesIO(blob), validate_crcs=True).records:
            n += isinstance(record, Message)
    except EndOfFile:
        pass
    return n


def follow(base, run_id, got):
    """Streams a run from frame 0; when it ends interrupted, its retry. got[id] = seqs."""
    ws_base = base.replace("http://", "ws://")
    while True:
        seqs = []
        got[run_id] = seqs
        status = None
        with connect(f"{ws_base}/v1/runs/{run_id}/probes",
                     additional_headers={"Authorization": f"Bearer {TOKEN}"},
                     open_timeout=30, max_size=None) as ws:
            for m in ws:
                d = json.loads(m)
                if d["type"] == "sample":
                    seqs.append(d["seq"])
                elif d["type"] == "status":
                    status = d
        if status is None:
            # The socket closed without a status (a node shutting down): resume.
            time.sleep(0.5)
            continue
        retry = status["run"]["links"].get("retry")
        if status["state"] == "interrupted" and retry:
            run_id = retry.rsplit("/", 1)[1]
            continue
        got["final"] = (run_id, status["state"])
        return


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sphonic", default=os.path.join(ROOT, "target/release/sphonic"))
    ap.add_argument("--database", default=os.environ.get("SPHONIC_TEST_DATABASE"))
    ap.add_argument("--store", default=os.environ.get("SPHONIC_TEST_STORE"))
    args = ap.parse_args()
    if not args.database:
        raise SystemExit("give --database postgres://... (or SPHONIC_TEST_DATABASE)")
    url = fresh_schema(args.database)
    data = tempfile.mkdtemp(prefix="sphonic-scale-")
    bin_ = os.path.abspath(args.sphonic)
    common_args = ["--database", url, "--lease", "1", "--bind", "127.0.0.1:0"]
    if args.store:
        # Parts of 64 KiB (scripts/s3-up's server takes them), so L goes up in several.
        prefix = f"{args.store.rstrip('/')}/scale-{int(time.time() * 1000)}"
        common_args += ["--store", prefix, "--store-part-size", "64K"]
        print(f"     run files in {prefix}; each process has its own data folder")

    def common(name):
        folder = os.path.join(data, name) if args.store else data
        os.makedirs(folder, exist_ok=True)
        return [*common_args, "--data", folder]
    procs = []
    t_start = time.time()
    try:
        a = Proc("api-a", [bin_, "serve", "--workers", "none", *common("api-a")], data)
        b = Proc("api-b", [bin_, "serve", "--workers", "none", *common("api-b")], data)
        workers = {
            "w1": Proc("w1", [bin_, "worker", "--gpu", "--cpu", "1", *common("w1")], data),
            "w2": Proc("w2", [bin_, "worker", "--gpu", "--cpu", "1", *common("w2")], data),
            "w3": Proc("w3", [bin_, "worker", "--cpu", "2", *common("w3")], data),
        }
        procs = [a, b, *workers.values()]
        scenes = {name: open(os.path.join(ROOT, "scenes", name + ".toml")).read() for name in MIX}
        long_scene = re.sub(r"(?m)^duration = .*$", "duration = 0.2", scenes["sph-piston-1d"])
        long_id = http(a.url, "/v1/runs", "POST", long_scene.encode(), "application/toml")["id"]
        ids = [long_id]
        for i in range(29):
            name = MIX[i % len(MIX)]
            ids.append(http(a.url, "/v1/runs", "POST", scenes[name].encode(), "application/toml")["id"])
        check(len(set(ids)) == 30, f"30 runs submitted to API node A ({len(set(ids))} ids)")

        got = {}
        client = threading.Thread(target=follow, args=(b.url, long_id, got), daemon=True)
        client.start()

        # Kill -9 the worker holding L once L has run for a second.
        deadline = time.time() + 120
        killed = None
        while time.time() < deadline:
            r = http(b.url, f"/v1/runs/{long_id}")
            if r["state"] == "running" and r["started_at"]:
                # With a bucket, long enough for closed chunks to have gone up in parts (the
                # recorder closes one every second).
                time.sleep(2.5 if args.store else 1.0)
                who = holder(url, long_id)
                if not who:
                    print(f"     L ended before the kill: {http(b.url, f'/v1/runs/{long_id}')['state']}")
                    break
                # L's file so far, from B, which asks the worker recording it.
                t_read = time.time()
                while True:
                    status, complete, blob = running_file(b.url, long_id)
                    # 409 until the first chunk closes (one a second).
                    if status != 409 or time.time() - t_read > 5:
                        break
                    time.sleep(0.2)
                n = prefix_messages(blob) if status == 200 else 0
                check(status == 200 and complete == "false" and blob[:8] == b"\x89MCAP0\r\n"
                      and n > 0, f"L's file while it runs, from B (a node that does not record "
                                 f"it): {status}, X-Sphonic-Complete {complete}, {len(blob)} B, "
                                 f"{n} messages")
                status, _, head = running_file(b.url, long_id, "bytes=0-99")
                check(status == 206 and head == blob[:100],
                      f"a range of it from B: {status}, {len(head)} B, the same bytes")
                pid = int(who.split("/")[0].rsplit("-", 1)[1])
                killed = next((n for n, w in workers.items() if w.p.pid == pid), None)
                if killed:
                    workers[killed].kill9()
                break
            time.sleep(0.1)
        check(killed is not None, f"kill -9 the worker holding the long run L ({killed})")
        a.kill9()
        check(True, "kill -9 API node A")

        # Wait on B for every run to end (retries included).
        deadline = time.time() + 600
        while time.time() < deadline:
            listed = http(b.url, "/v1/runs?limit=200")["runs"]
            if len(listed) >= 30 and all(r["state"] not in ("queued", "running") for r in listed):
                break
            time.sleep(0.5)
        runs = {r["id"]: r for r in http(b.url, "/v1/runs?limit=200")["runs"]}
        direct = retried = bad = 0
        for i in ids:
            r = runs[i]
            if r["state"] == "succeeded":
                direct += 1
                continue
            retry = r["links"].get("retry")
            rr = runs.get(retry.rsplit("/", 1)[1]) if retry else None
            if r["state"] == "interrupted" and rr and rr["state"] == "succeeded":
                retried += 1
            else:
                bad += 1
                print(f"     run {i}: {r['state']} {r.get('error')} retry {rr and rr['state']}")
        check(bad == 0, f"every run ended succeeded ({direct}) or interrupted and then retried to "
                        f"success ({retried}); {bad} otherwise")

        # Every succeeded run's file, from B, in Python's mcap reader.
        files = messages = 0
        for r in runs.values():
            if r["state"] != "succeeded":
                continue
            blob = http(b.url, f"/v1/runs/{r['id']}/result.mcap")
            reader = make_reader(io.BytesIO(blob))
            n = sum(1 for _ in reader.iter_messages())
            files += 1
            messages += n
            if n == 0:
                failures.append(f"run {r['id']}: no messages in its file")
        check(files == direct + retried, f"{files} run files downloaded from B and read by mcap "
                                          f"({messages} messages)")

        # L itself: interrupted by the kill; with a bucket, its parts were completed and the
        # file repaired by a node that found L's lease expired.
        if args.store and runs[long_id]["state"] == "interrupted":
            n, outcome, size = 0, None, 0
            try:
                blob = http(b.url, f"/v1/runs/{long_id}/result.mcap")
                size = len(blob)
                reader = make_reader(io.BytesIO(blob))
                n = sum(1 for _ in reader.iter_messages())
                outcome = next((m.metadata.get("outcome") for m in reader.iter_metadata()
                                if m.name == "run"), None)
            except urllib.error.HTTPError as e:
                print(f"     L's file: {e.code} {e.read().decode(errors='replace')}")
            check(n > 0 and outcome == "interrupted",
                  f"the killed run L's file ({size} B, parts uploaded while it ran) downloads "
                  f"from B repaired: {n} messages, outcome {outcome}")

        # The client on B: every frame of L's retry, in order.
        client.join(120)
        final = got.get("final")
        check(final is not None and final[1] == "succeeded" and final[0] != long_id,
              f"the client on B followed L to its retry, which succeeded ({final})")
        if final:
            seqs = got[final[0]]
            blob = http(b.url, f"/v1/runs/{final[0]}/result.mcap")
            reader = make_reader(io.BytesIO(blob))
            per_topic = {}
            for _, channel, _ in reader.iter_messages():
                if channel.topic.startswith("/probes/"):
                    per_topic[channel.topic] = per_topic.get(channel.topic, 0) + 1
            frames = min(per_topic.values()) if per_topic else 0
            check(seqs == list(range(len(seqs))) and len(seqs) == frames and frames > 0,
                  f"the client on B got every frame of the retry: {len(seqs)} in order, the "
                  f"file holds {frames}; before the kill it had {len(got.get(long_id, []))} of L")
        # Cancel on B reaches the worker (another process) holding a running run.
        cid = http(b.url, "/v1/runs", "POST", long_scene.encode(), "application/toml")["id"]
        deadline = time.time() + 60
        while http(b.url, f"/v1/runs/{cid}")["state"] != "running" and time.time() < deadline:
            time.sleep(0.05)
        t_cancel = time.time()
        req = urllib.request.Request(f"{b.url}/v1/runs/{cid}/cancel", method="POST")
        req.add_header("Authorization", f"Bearer {TOKEN}")
        with urllib.request.urlopen(req, timeout=30) as r:
            answer = json.loads(r.read())
            code = r.status
        while http(b.url, f"/v1/runs/{cid}")["state"] == "running" and time.time() < deadline:
            time.sleep(0.05)
        r = http(b.url, f"/v1/runs/{cid}")
        check(code == 202 and answer["cancel_requested"] and r["state"] == "cancelled",
              f"cancel on B stops the run a worker holds: {code}, then {r['state']} after "
              f"{time.time() - t_cancel:.2f} s (a heartbeat comes every third of the 1 s lease)")
        print(f"scale test: {time.time() - t_start:.1f} s", flush=True)
    finally:
        for p in procs:
            p.stop()
        if failures:
            for p in procs:
                print(f"--- {p.name}.log (tail)")
                print("".join(open(os.path.join(data, f"{p.name}.log")).readlines()[-15:]))
        if os.environ.get("SCALE_KEEP"):
            print(f"     data kept in {data}")
        else:
            shutil.rmtree(data, ignore_errors=True)
    if failures:
        print(f"\n{len(failures)} scale check(s) failed")
        sys.exit(1)
    print("\nscale: every check passed")


if __name__ == "__main__":
    main()

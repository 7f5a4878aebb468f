#!/usr/bin/env python3
"""The chaos test (issue 20): kill -9 `sphonic serve` at random points of a mixed queue.

What it does:
  - starts `sphonic serve` (SQLite and local run files in a temp folder, a token, 2 CPU
    workers beside the GPU worker) and submits 20 mixed runs (lumped, FDTD, SPH), each with
    max_attempts 5;
  - a WebSocket client follows every other run from frame 0, reconnecting with
    `from_seq` = last + 1 whenever its socket drops, and following the retry when the run
    ends interrupted;
  - kills the server with SIGKILL at random moments (uniform 0.05 to 4 s after each start,
    so some land in the start-up's recovery) and starts it again on the same folder, --kills
    times, then lets the queue drain.
Then it checks:
  - every run ends succeeded, or interrupted and retried until its retry succeeded, or
    failed with a reason (a non-empty `error`);
  - every attempt's file (one killed before its first write has none) downloads and opens
    in Python `mcap` (chunk CRCs checked, its summary read) and in @mcap/core's stream and
    indexed readers (tests/interop/read_mcap.cjs, with --node-modules);
  - a late client's replay of every attempt (from frame 0) has every frame of the file once,
    in order, with the file's values;
  - each live client got no frame twice and none missing across its reconnects: frames
    0..n-1 of the attempt; for a succeeded attempt n is the file's frame count and the
    values are the file's; for an interrupted one the file holds a prefix of what the client
    saw (the frames after its last closed chunk died with the process), equal to it.
Prints the counts and the seed. Exit 1 on a failed check.

Usage: tests/scale/chaos.py --sphonic target/release/sphonic [--kills 6] [--seed N]
       [--node-modules DIR]   (DIR from `npm install --prefix X @mcap/core fzstd`: X/node_modules)
"""
import argparse
import io
import json
import os
import random
import re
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
TOKEN = "chaos-test-token"
MIX = ["lumped-sine-linear", "sph-piston-1d", "fdtd-pulse-2d", "lumped-triangle", "sph-sod-1d",
       "fdtd-free-field-2d", "lumped-solitons", "sph-helium-1d"]
FINAL = {"succeeded", "failed", "diverged", "cancelled", "interrupted"}
failures = []


def check(ok, what):
    print(("ok   " if ok else "FAIL ") + what, flush=True)
    if not ok:
        failures.append(what)


class Server:
    """One `sphonic serve` process after another on the same data folder."""

    def __init__(self, binary, data):
        self.binary, self.data = binary, data
        self.url = None
        self.p = None
        self.starts = 0
        self.lock = threading.Lock()

    def start(self):
        log = open(os.path.join(self.data, f"serve-{self.starts}.log"), "w")
        self.p = subprocess.Popen(
            [self.binary, "serve", "--bind", "127.0.0.1:0", "--data", self.data,
             "--cpu-workers", "2", "--token", TOKEN],
            stdout=subprocess.PIPE, stderr=log, text=True,
            env=dict(os.environ, SPHONIC_LOG="info,sphonic::access=off"))
        line = self.p.stdout.readline()
        m = re.search(r"(http://[0-9.:]+)", line)
        if not m:
            raise SystemExit(f"the server did not start: {line!r}; see {log.name}")
        threading.Thread(target=self.p.stdout.read, daemon=True).start()
        with self.lock:
            self.url = m.group(1)
        self.starts += 1

    def kill9(self):
        self.p.send_signal(signal.SIGKILL)
        self.p.wait()

    def stop(self):
        if self.p and self.p.poll() is None:
            self.p.send_signal(signal.SIGTERM)
            try:
                self.p.wait(30)
            except subprocess.TimeoutExpired:
                self.p.kill()

    def base(self):
        with self.lock:
            return self.url


def http(server, path, method="GET", body=None, ctype=None, tries=200):
    """A request to whichever server is up; retried while it is down (it is being killed)."""
    for _ in range(tries):
        req = urllib.request.Request(server.base() + path, data=body, method=method)
        req.add_header("Authorization", f"Bearer {TOKEN}")
        if ctype:
            req.add_header("Content-Type", ctype)
        try:
            with urllib.request.urlopen(req, timeout=30) as r:
                data = r.read()
                return json.loads(data) if r.headers.get_content_type() == "application/json" else data
        except urllib.error.HTTPError:
            raise
        except (urllib.error.URLError, ConnectionError, TimeoutError, OSError):
            time.sleep(0.1)
    raise SystemExit(f"no server answered {method} {path}")


def stream(server, run_id, from_seq, frames, values):
    """Reads a run's stream from `from_seq` into frames (seqs) and values (seq -> sample);
    the final status, or None when the socket dropped first."""
    ws_base = server.base().replace("http://", "ws://")
    try:
        with connect(f"{ws_base}/v1/runs/{run_id}/probes?from_seq={from_seq}",
                     additional_headers={"Authorization": f"Bearer {TOKEN}"},
                     open_timeout=10, close_timeout=2, max_size=None) as ws:
            for m in ws:
                d = json.loads(m)
                if d["type"] == "sample":
                    frames.append(d["seq"])
                    values[d["seq"]] = d["probes"]
                elif d["type"] == "status":
                    return d
    except Exception:
        return None
    return None


def follow(server, run_id, got, stop):
    """A live client: run_id's stream, resumed after every drop, then its retries.
    got[attempt id] = (seqs in arrival order, {seq: sample})."""
    while not stop.is_set():
        frames, values = got.setdefault(run_id, ([], {}))
        status = stream(server, run_id, frames[-1] + 1 if frames else 0, frames, values)
        if status is None:
            time.sleep(0.1)
            continue
        retry = status["run"]["links"].get("retry")
        if status["state"] == "interrupted" and retry:
            run_id = retry.rsplit("/", 1)[1]
            continue
        return


def file_frames(data):
    """The file's frames: seq -> {probe: message}, from its /probes/<name> messages (Python
    `mcap`, chunk CRCs checked, the summary read)."""
    reader = make_reader(io.BytesIO(data), validate_crcs=True)
    summary = reader.get_summary()
    if summary is None:
        raise ValueError("no summary")
    per_probe = {}
    for _, channel, message in reader.iter_messages():
        if channel.topic.startswith("/probes/"):
            per_probe.setdefault(channel.topic[len("/probes/"):], []).append(
                json.loads(message.data))
    names = sorted(per_probe)
    n = min((len(v) for v in per_probe.values()), default=0)
    return [{name: per_probe[name][k] for name in names} for k in range(n)]


def chain(server, run_id):
    """A run and its retries, in order: (id, record) pairs."""
    out = []
    while run_id:
        r = http(server, f"/v1/runs/{run_id}")
        out.append((run_id, r))
        retry = r["links"].get("retry")
        run_id = retry.rsplit("/", 1)[1] if retry else None
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sphonic", default=os.path.join(ROOT, "target/release/sphonic"))
    ap.add_argument("--kills", type=int, default=6)
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--node-modules", default=os.environ.get("SPHONIC_NODE_MODULES"),
                    help="node_modules with @mcap/core and fzstd (the second reader)")
    args = ap.parse_args()
    seed = args.seed if args.seed is not None else random.randrange(1 << 30)
    rng = random.Random(seed)
    print(f"     seed {seed} (--seed {seed} repeats the kill times)")
    data = tempfile.mkdtemp(prefix="sphonic-chaos-")
    server = Server(os.path.abspath(args.sphonic), data)
    server.start()
    t0 = time.time()
    stop = threading.Event()
    try:
        scenes = {n: open(os.path.join(ROOT, "scenes", n + ".toml")).read() for n in MIX}
        ids = []
        for i in range(args.runs):
            text = scenes[MIX[i % len(MIX)]]
            ids.append(http(server, "/v1/runs?max_attempts=5", "POST", text.encode(),
                            "application/toml")["id"])
        check(len(set(ids)) == args.runs, f"{args.runs} mixed runs submitted")
        got = {}
        clients = [threading.Thread(target=follow, args=(server, i, got, stop), daemon=True)
                   for i in ids[::2]]
        for c in clients:
            c.start()

        kill_times = []
        for k in range(args.kills):
            time.sleep(rng.uniform(0.05, 4.0))
            running = [r for r in http(server, "/v1/runs?limit=100")["runs"]
                       if r["state"] == "running"]
            kill_times.append((round(time.time() - t0, 2), len(running)))
            server.kill9()
            server.start()
        print(f"     {args.kills} kills at (s after the start, runs running): {kill_times}")

        # Let the queue drain.
        deadline = time.time() + 600
        chains = {}
        while time.time() < deadline:
            chains = {i: chain(server, i) for i in ids}
            if all(c[-1][1]["state"] in FINAL for c in chains.values()):
                break
            time.sleep(0.5)
        for c in clients:
            c.join(60)
        stop.set()

        ends = {"succeeded": 0, "retried to success": 0, "failed with a reason": 0}
        bad = []
        for i, c in chains.items():
            last = c[-1][1]
            if last["state"] == "succeeded":
                ends["succeeded" if len(c) == 1 else "retried to success"] += 1
            elif last["state"] in FINAL and last.get("error"):
                ends["failed with a reason"] += 1
            else:
                bad.append((i, last["state"], last.get("error")))
            for _, r in c[:-1]:
                if r["state"] != "interrupted":
                    bad.append((i, f"retried from {r['state']}", r.get("error")))
        attempts = [(i, r) for c in chains.values() for i, r in c]
        check(not bad, f"every run ended succeeded, retried to success or failed with a reason: "
                       f"{ends}, {len(attempts)} attempts; other: {bad}")

        # Every attempt's file: both readers, a late client's replay, the live clients.
        files, frames_total = {}, 0
        folder = os.path.join(data, "downloads")
        os.makedirs(folder)
        unread, no_file = [], []
        for i, r in attempts:
            if "result" not in r["links"]:
                # A kill between the claim and the recorder's first write (an SPH run's
                # set-up) leaves an interrupted attempt with nothing recorded, so no file;
                # its retry carries the run. Any other attempt without a file fails below.
                if r["state"] == "interrupted" and not os.path.exists(
                        os.path.join(data, "runs", f"{i}.mcap")):
                    no_file.append(i)
                continue
            body = http(server, f"/v1/runs/{i}/result.mcap")
            path = os.path.join(folder, f"{i}.mcap")
            with open(path, "wb") as f:
                f.write(body)
            try:
                files[i] = file_frames(body)
                frames_total += len(files[i])
            except Exception as e:
                unread.append(f"{i} ({r['state']}): {e}")
        interrupted = sum(1 for _, r in attempts if r["state"] == "interrupted")
        check(not unread and len(files) + len(no_file) == len(attempts),
              f"{len(files)} of {len(attempts)} attempts' files ({interrupted} interrupted) open "
              f"in Python mcap with CRCs and summary, {frames_total} frames; {len(no_file)} "
              f"interrupted before their file began; unread: {unread}")
        if args.node_modules:
            js = subprocess.run(["node", os.path.join(ROOT, "tests/interop/read_mcap.cjs"),
                                 *sorted(os.path.join(folder, f) for f in os.listdir(folder))],
                                env=dict(os.environ, NODE_PATH=args.node_modules),
                                capture_output=True, text=True)
            read = js.stdout.count("(@mcap/core")
            check(js.returncode == 0 and read == len(files),
                  f"{read} of {len(files)} files open in @mcap/core's stream and indexed "
                  f"readers" + ("" if js.returncode == 0 else f":\n{js.stdout}{js.stderr}"))
        else:
            print("     no --node-modules: @mcap/core not run")

        replay_bad = []
        for i, want in files.items():
            seqs, values = [], {}
            status = stream(server, i, 0, seqs, values)
            if status is None or seqs != list(range(len(want))) or \
                    any(values[k] != want[k] for k in seqs):
                replay_bad.append(f"{i}: {len(seqs)} frames replayed of {len(want)}")
        check(not replay_bad, f"late replay of {len(files)} files: every frame once, in order, "
                              f"the file's values; bad: {replay_bad}")

        live_bad, live_frames = [], 0
        states = dict(attempts)
        for i, (seqs, values) in got.items():
            live_frames += len(seqs)
            want = files.get(i, [])
            state = states[i]["state"]
            if seqs != list(range(len(seqs))):
                dup = len(seqs) - len(set(seqs))
                live_bad.append(f"{i}: {dup} duplicated, not 0..{len(seqs) - 1} in order")
            elif state == "succeeded" and len(seqs) != len(want):
                live_bad.append(f"{i}: {len(seqs)} frames streamed, the file has {len(want)}")
            elif len(want) > len(seqs):
                live_bad.append(f"{i} ({state}): the file has {len(want)} frames, the client "
                                f"{len(seqs)}")
            elif any(values[k] != want[k] for k in range(len(want))):
                live_bad.append(f"{i}: values differ from the file")
        check(not live_bad, f"{len(got)} live attempts followed across {server.starts - 1} "
                            f"restarts, {live_frames} frames: none twice, none missing, the "
                            f"file's values; bad: {live_bad}")
        print(f"     runs {args.runs}, attempts {len(attempts)}, kills {args.kills}, "
              f"files read {len(files)}, {time.time() - t0:.1f} s")
    finally:
        stop.set()
        server.stop()
    if failures:
        print(f"{len(failures)} checks failed; logs in {data}")
        sys.exit(1)
    print("chaos test: ok")


if __name__ == "__main__":
    main()

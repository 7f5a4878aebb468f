"""sphonic_client against a live `sphonic serve --token` (started here, on an ephemeral port).

References: the run file the server recorded (what a stream delivers must equal it frame for
frame), the runs' own sequence numbers (no gap, no duplicate, also across a connection cut
mid-run by a proxy), and the API's problem documents (the exceptions name the field).

    SPHONIC_BIN=target/release/sphonic python3 -m unittest discover -s api/python/tests -v
"""

import os
import re
import socket
import subprocess
import sys
import tempfile
import threading
import time
import unittest
import struct
from pathlib import Path

import numpy as np

from sphonic_client import Client, ProblemError, ServerUnreachable, read_probes

ROOT = Path(__file__).resolve().parents[3]
BIN = os.environ.get("SPHONIC_BIN") or str(ROOT / "target" / "release" / "sphonic")
TOKEN = "python-client-token"


def start_server(data):
    proc = subprocess.Popen([BIN, "serve", "--bind", "127.0.0.1:0", "--data", str(data), "--token", TOKEN],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while time.time() - t0 < 30:
        m = re.search(r"http://127\.0\.0\.1:\d+", proc.stdout.readline() or "")
        if m:
            return proc, m.group(0)
        if proc.poll() is not None:
            break
    proc.kill()
    raise RuntimeError(f"sphonic serve did not start: {proc.stderr.read()}")


def float_wav(data):
    """(sample rate, float32 samples) of a mono 32-bit float WAV (Python's `wave` reads only
    integer PCM)."""
    assert data[:4] == b"RIFF" and data[8:12] == b"WAVE", data[:12]
    pos, rate, samples = 12, None, None
    while pos + 8 <= len(data):
        kind, size = data[pos:pos + 4], struct.unpack("<I", data[pos + 4:pos + 8])[0]
        body = data[pos + 8:pos + 8 + size]
        if kind == b"fmt ":
            fmt, channels, rate = struct.unpack("<HHI", body[:8])
            bits = struct.unpack("<H", body[14:16])[0]
            # 3: IEEE float; 0xFFFE: extensible, its sub-format's first two bytes say float (3).
            sub = struct.unpack("<H", body[24:26])[0] if fmt == 0xFFFE else fmt
            assert (channels, bits, sub) == (1, 32, 3), (fmt, channels, bits, sub)
        elif kind == b"data":
            samples = np.frombuffer(body, dtype="<f4")
        pos += 8 + size + (size & 1)
    return rate, samples


class CuttingProxy:
    """A TCP proxy to the server that cuts the first probe-stream connection (both ways,
    abruptly) once it has passed `after` bytes to the client, and calls `on_cut` then."""

    def __init__(self, upstream, after, on_cut):
        host, port = upstream.rsplit("//", 1)[1].split(":")
        self.upstream = (host, int(port))
        self.after = after
        self.on_cut = on_cut
        self.cuts = 0
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.url = f"http://127.0.0.1:{self.listener.getsockname()[1]}"
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self):
        while True:
            try:
                client, _ = self.listener.accept()
            except OSError:
                return
            threading.Thread(target=self._serve, args=(client,), daemon=True).start()

    def _serve(self, client):
        up = socket.create_connection(self.upstream)
        first = client.recv(65536)
        cut = b"/probes" in first.split(b"\r\n", 1)[0] and self.cuts == 0
        if cut:
            self.cuts += 1
        up.sendall(first)

        def pump(src, dst, limit):
            sent = 0
            try:
                while True:
                    data = src.recv(65536)
                    if not data:
                        break
                    dst.sendall(data)
                    sent += len(data)
                    if limit and sent >= limit:
                        self.on_cut()
                        break
            except OSError:
                pass
            for s in (src, dst):
                try:
                    s.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass
                s.close()

        threading.Thread(target=pump, args=(client, up, None), daemon=True).start()
        pump(up, client, self.after if cut else None)

    def close(self):
        self.listener.close()


class ClientTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.proc, cls.url = start_server(Path(cls.tmp.name) / "data")
        cls.client = Client(cls.url, token=TOKEN)

    @classmethod
    def tearDownClass(cls):
        cls.proc.terminate()
        cls.proc.wait(timeout=30)
        cls.tmp.cleanup()

    def path(self, name):
        return Path(self.tmp.name) / name

    def test_submit_stream_download_equal_the_run_file(self):
        run = self.client.submit("lumped-open-tube")
        frames = list(run.stream())
        self.assertEqual(run.state, "succeeded", run.info)
        seqs = [f.seq for f in frames]
        self.assertEqual(seqs, list(range(len(frames))), "gap or duplicate")
        series = run.probes(run.download(self.path("tube.mcap")))
        recorded = series["near-end"]["pressure"]
        streamed = np.array([f.pressure("near-end") for f in frames])
        print(f"\nlumped-open-tube: {len(frames)} frames streamed, {len(recorded)} recorded")
        self.assertEqual(len(streamed), len(recorded))
        np.testing.assert_array_equal(streamed, recorded)
        np.testing.assert_array_equal(np.array([f.t for f in frames]), series["near-end"]["t"])
        self.assertEqual(read_probes(self.path("tube.mcap"))["near-end"]["velocity"].shape[0], len(recorded))

    def test_a_stream_cut_mid_run_resumes_with_no_gap_and_no_duplicate(self):
        states = []
        run_box = {}

        def on_cut():
            states.append(Client(self.url, token=TOKEN).run(run_box["id"]).state)

        # sph-pulse-1d on sph-cpu runs a few seconds here; the cut comes after 20 kB of frames.
        proxy = CuttingProxy(self.url, 20_000, on_cut)
        try:
            client = Client(proxy.url, token=TOKEN)
            run = client.submit("sph-pulse-1d", backend="sph-cpu")
            run_box["id"] = run.id
            frames = list(run.stream())
        finally:
            proxy.close()
        self.assertEqual(run.state, "succeeded", run.info)
        seqs = [f.seq for f in frames]
        recorded = run.probes(run.download(self.path("pulse.mcap")))
        n = len(recorded["r-0.3"]["pressure"])
        print(f"\ncut at run state {states}, {run.reconnects} reconnect(s): {len(seqs)} frames received, "
              f"{n} recorded, seq {seqs[0]}..{seqs[-1]}")
        self.assertEqual(proxy.cuts, 1)
        self.assertEqual(states, ["running"], "the cut must come while the run runs")
        self.assertGreaterEqual(run.reconnects, 1)
        self.assertEqual(seqs, list(range(n)), "a gap or a duplicate across the cut")
        np.testing.assert_array_equal(np.array([f.pressure("r-0.3") for f in frames]), recorded["r-0.3"]["pressure"])

    def test_errors_name_the_field(self):
        text = (ROOT / "scenes" / "lumped-open-tube.toml").read_text().replace("duration = 1.0", "duration = -1.0")
        with self.assertRaises(ProblemError) as e:
            self.client.submit(text)
        print(f"\n{e.exception}")
        self.assertEqual(e.exception.status, 422)
        self.assertEqual(e.exception.fields, ["duration"])
        self.assertIn("duration", str(e.exception))
        with self.assertRaises(ProblemError) as e:
            Client(self.url, token="wrong").scenes()
        self.assertEqual((e.exception.status, e.exception.slug), (401, "unauthorized"))
        with self.assertRaises(ValueError) as e:
            self.client.submit("no-such-scene")
        self.assertIn("lumped-open-tube", str(e.exception))
        with self.assertRaises(ProblemError) as e:
            self.client.submit("lumped-open-tube", backend="warp-drive")
        self.assertIn("backend", e.exception.detail)
        # A port nobody listens on.
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        s.close()
        with self.assertRaises(ServerUnreachable):
            Client(f"http://127.0.0.1:{port}", timeout=2).scenes()

    def test_wav_and_the_command_line(self):
        out = self.path("cli.mcap")
        env = dict(os.environ, SPHONIC_SERVER=self.url, SPHONIC_TOKEN=TOKEN)
        r = subprocess.run([sys.executable, "-m", "sphonic_client.cli", "run", "lumped-triangle", "--quiet",
                            "--out", str(out)], env=env, capture_output=True, text=True, timeout=120)
        print(f"\n{r.stdout}{r.stderr}")
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertTrue(out.exists())
        run_id = re.search(r"as run ([0-9a-f-]{36})", r.stdout).group(1)
        run = self.client.run(run_id)
        name, series = next(iter(read_probes(out).items()))
        rate, samples = float_wav(run.wav(name, self.path("probe.wav")).read_bytes())
        print(f"WAV of {name}: {len(samples)} samples at {rate} Hz")
        self.assertEqual(rate, round(1 / np.median(np.diff(series["t"]))))
        np.testing.assert_array_equal(samples, series["pressure"].astype(np.float32))
        r = subprocess.run([sys.executable, "-m", "sphonic_client.cli", "status", "not-a-uuid"], env=env,
                           capture_output=True, text=True, timeout=60)
        print(r.stderr)
        self.assertEqual(r.returncode, 3)
        self.assertIn("400", r.stderr)


if __name__ == "__main__":
    unittest.main()

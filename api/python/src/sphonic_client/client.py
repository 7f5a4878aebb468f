"""`Client` and `Run`: the sphonic service's API v1 (api/openapi.yaml) from Python."""

import json
import os
import time
import urllib.error
import urllib.parse
import urllib.request
import warnings
from dataclasses import dataclass
from pathlib import Path

from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import connect

from .errors import ProblemError, ServerUnreachable, StreamEnded
from .files import read_probes

FINAL_STATES = ("succeeded", "failed", "diverged", "cancelled", "interrupted")


@dataclass(frozen=True)
class Frame:
    """One probe frame of a run: `seq` (the frame index), `t` (simulated s) and, per probe
    name, the exact `/probes/<name>` message of the run file (`pressure` = p − p0 in Pa,
    `velocity`, `density`, ...)."""

    seq: int
    t: float
    probes: dict

    def pressure(self, probe):
        return self.probes[probe]["pressure"]


def _problem(status, body, reason, method, path):
    """A `ProblemError` from an error answer's body (problem+json, or any text)."""
    text = body.decode("utf-8", "replace")
    try:
        problem = json.loads(text)
        if not isinstance(problem, dict):
            raise ValueError
    except ValueError:
        problem = {"title": reason or "", "detail": text.strip()}
    return ProblemError(status, problem, method, path)


def _http_problem(e, method, path):
    return _problem(e.code, e.read(), e.reason, method, path)


class Client:
    """A sphonic server.

    `Client(url=None, token=None)`: the URL defaults to `$SPHONIC_SERVER`, else
    http://127.0.0.1:8080, and the token to `$SPHONIC_TOKEN`.
    Every error answer raises `ProblemError` (with the field paths of a scene's problems in
    `.errors`); no answer raises `ServerUnreachable`.
    """

    def __init__(self, url=None, token=None, timeout=30.0):
        url = url or os.environ.get("SPHONIC_SERVER") or "http://127.0.0.1:8080"
        self.url = url.rstrip("/")
        self.token = token if token is not None else os.environ.get("SPHONIC_TOKEN") or None
        self.timeout = timeout

    def __repr__(self):
        return f"Client({self.url!r})"

    # ---- HTTP ----

    def _headers(self, extra=None):
        h = dict(extra or {})
        if self.token:
            h["Authorization"] = f"Bearer {self.token}"
        return h

    def request(self, method, path, body=None, content_type=None, headers=None):
        """One request; returns (status, headers, body bytes)."""
        h = self._headers(headers)
        if content_type:
            h["Content-Type"] = content_type
        req = urllib.request.Request(self.url + path, data=body, method=method, headers=h)
        try:
            with urllib.request.urlopen(req, timeout=self.timeout) as r:
                return r.status, r.headers, r.read()
        except urllib.error.HTTPError as e:
            raise _http_problem(e, method, path) from None
        except (urllib.error.URLError, OSError) as e:
            raise ServerUnreachable(self.url, getattr(e, "reason", e)) from None

    def json(self, method, path, body=None, content_type=None, headers=None):
        _, _, data = self.request(method, path, body, content_type, headers)
        return json.loads(data) if data else None

    # ---- scenes ----

    def scenes(self):
        """The bundled scenes: [{name, method, dims, description, estimate, source}]."""
        return self.json("GET", "/v1/scenes")["scenes"]

    def _scene(self, scene):
        """(body, content type) of a scene given as a dict, a file, TOML/JSON text or the
        name of a bundled scene."""
        if isinstance(scene, dict):
            return json.dumps(scene).encode(), "application/json"
        if isinstance(scene, Path) or (isinstance(scene, str) and "\n" not in scene and Path(scene).is_file()):
            path = Path(scene)
            kind = "application/json" if path.suffix.lower() == ".json" else "application/toml"
            return path.read_bytes(), kind
        if not isinstance(scene, str):
            raise TypeError(f"a scene is a dict, a path, TOML/JSON text or a bundled name, not {type(scene).__name__}")
        text = scene
        if "\n" in text or "=" in text or text.lstrip().startswith("{"):
            kind = "application/json" if text.lstrip().startswith("{") else "application/toml"
            return text.encode(), kind
        names = []
        for s in self.scenes():
            if s["name"] == text:
                return s["source"].encode(), "application/toml"
            names.append(s["name"])
        raise ValueError(f"{text!r}: no such file, and the server bundles no scene of that name "
                         f"(it has {', '.join(names)})")

    def check(self, scene, backend="auto"):
        """Validates a scene and estimates its cost without running it."""
        body, kind = self._scene(scene)
        q = urllib.parse.urlencode({"backend": backend})
        return self.json("POST", f"/v1/scenes/check?{q}", body, kind)

    # ---- runs ----

    def submit(self, scene, backend="auto", max_attempts=None, idempotency_key=None):
        """Queues a scene (dict, path, text or bundled name) and returns its `Run`."""
        body, kind = self._scene(scene)
        q = {"backend": backend}
        if max_attempts is not None:
            q["max_attempts"] = str(max_attempts)
        headers = {"Idempotency-Key": idempotency_key} if idempotency_key else None
        info = self.json("POST", f"/v1/runs?{urllib.parse.urlencode(q)}", body, kind, headers)
        return Run(self, info["id"], info)

    def run(self, run_id):
        """An existing run by id."""
        return Run(self, run_id, self.json("GET", f"/v1/runs/{run_id}"))

    def runs(self, state=None, method=None, scene=None, limit=None):
        """Runs, newest first, over as many pages as it takes (at most `limit`)."""
        cursor, n = None, 0
        while True:
            q = {k: v for k, v in (("state", state), ("method", method), ("scene", scene), ("cursor", cursor)) if v}
            q["limit"] = "200" if limit is None else str(max(1, min(200, limit - n)))
            page = self.json("GET", f"/v1/runs?{urllib.parse.urlencode(q)}")
            for info in page["runs"]:
                yield Run(self, info["id"], info)
                n += 1
                if limit is not None and n >= limit:
                    return
            cursor = page["next_cursor"]
            if not cursor:
                return

    def health(self):
        return self.json("GET", "/healthz")


class Run:
    """One run on the server. `info` is its last-fetched resource (the `Run` schema)."""

    def __init__(self, client, run_id, info=None):
        self.client = client
        self.id = run_id
        self.info = info or {}
        # Frames the server skipped because this client fell behind the live head.
        self.skipped = 0
        # Times a stream was resumed after its connection dropped.
        self.reconnects = 0

    def __repr__(self):
        return f"Run({self.id!r}, {self.info.get('scene')!r}, {self.state!r})"

    @property
    def state(self):
        return self.info.get("state")

    @property
    def done(self):
        return self.state in FINAL_STATES

    def refresh(self):
        self.info = self.client.json("GET", f"/v1/runs/{self.id}")
        return self.info

    def cancel(self):
        self.info = self.client.json("POST", f"/v1/runs/{self.id}/cancel")
        return self.info

    def delete(self):
        self.client.request("DELETE", f"/v1/runs/{self.id}")

    def wait(self, timeout=None, poll=0.5):
        """Polls until the run has ended; returns its resource. `TimeoutError` after
        `timeout` seconds."""
        t0 = time.monotonic()
        while not self.refresh() or not self.done:
            if timeout is not None and time.monotonic() - t0 > timeout:
                raise TimeoutError(f"run {self.id} still {self.state} after {timeout} s")
            time.sleep(poll)
        return self.info

    def stream(self, probes=None, every=1, from_seq=0, retries=8):
        """Yields the run's probe frames (`Frame`) in order, live while it runs, until it
        ends; then `self.info` is its final resource.

        A dropped connection (or a server restart) is resumed from the frame after the last
        one received (`from_seq`), so no frame is lost or repeated; after `retries` failed
        reconnects in a row it raises `StreamEnded`. A client that falls too far behind the
        live head is told so: the frames skipped are counted in `self.skipped`, with a
        warning.
        """
        next_seq = from_seq
        failures = 0
        base = self.client.url.replace("http", "ws", 1)
        while True:
            q = {"every": str(every), "from_seq": str(next_seq)}
            if probes:
                q["probes"] = ",".join(probes)
            url = f"{base}/v1/runs/{self.id}/probes?{urllib.parse.urlencode(q)}"
            try:
                with connect(url, additional_headers=self.client._headers() or None, max_size=None,
                             open_timeout=self.client.timeout) as ws:
                    for text in ws:
                        m = json.loads(text)
                        kind = m.get("type")
                        if kind == "sample":
                            failures = 0
                            if m["seq"] < next_seq:
                                continue
                            next_seq = m["seq"] + 1
                            yield Frame(m["seq"], m["t"], m["probes"])
                        elif kind == "lagged":
                            self.skipped += m["skipped"]
                            next_seq = m["seq"]
                            warnings.warn(f"run {self.id}: fell behind the live stream; "
                                          f"{m['skipped']} frames skipped", stacklevel=2)
                        elif kind == "status":
                            self.info = m["run"]
                            return
                    code = ws.close_code
                if code == 1000:
                    # Closed as finished without a status message: the run's resource says how.
                    self.refresh()
                    return
                raise ConnectionError(f"closed with {code}")
            except InvalidStatus as e:
                status = e.response.status_code
                problem = _problem(status, e.response.body or b"", "WebSocket refused", "GET",
                                   f"/v1/runs/{self.id}/probes")
                failures += 1
                # 503: too many streams open, for now; anything else is final.
                if status != 503 or failures > retries:
                    raise problem from None
            except (ConnectionClosed, ConnectionError, OSError, TimeoutError) as e:
                failures += 1
                if failures > retries:
                    raise StreamEnded(f"run {self.id}: the probe stream dropped {failures} times in a row "
                                      f"(last: {e}); frames up to {next_seq - 1} were received") from None
            self.reconnects += 1
            time.sleep(min(10.0, 0.2 * 2 ** failures))

    def download(self, path=None, chunk=1 << 20):
        """Saves the run file (the run must have ended) to `path` (default
        `<scene>-<id8>.mcap`); resumes a broken download with a Range request. Returns the path."""
        if path is None:
            info = self.info if self.info.get("scene") else self.refresh()
            path = f"{info['scene']}-{self.id[:8]}.mcap"
        path = Path(path)
        part = path.with_name(path.name + ".part")
        route = f"/v1/runs/{self.id}/result.mcap"
        etag = None
        for attempt in range(5):
            have = part.stat().st_size if part.exists() else 0
            headers = self.client._headers()
            if have and etag:
                headers.update({"Range": f"bytes={have}-", "If-Range": etag})
            req = urllib.request.Request(self.client.url + route, headers=headers)
            try:
                with urllib.request.urlopen(req, timeout=self.client.timeout) as r:
                    etag = r.headers.get("ETag")
                    mode = "ab" if r.status == 206 else "wb"
                    with open(part, mode) as f:
                        while True:
                            data = r.read(chunk)
                            if not data:
                                break
                            f.write(data)
                part.replace(path)
                return path
            except urllib.error.HTTPError as e:
                raise _http_problem(e, "GET", route) from None
            except (urllib.error.URLError, OSError) as e:
                if attempt == 4:
                    raise ServerUnreachable(self.client.url, getattr(e, "reason", e)) from None
                time.sleep(0.5 * 2 ** attempt)
        raise AssertionError("unreachable")

    def wav(self, probe, path=None, normalize=False):
        """Saves one probe as WAV (32-bit float, Pa unless `normalize`). Returns the path."""
        q = urllib.parse.urlencode({"normalize": "true" if normalize else "false"})
        _, _, data = self.client.request("GET", f"/v1/runs/{self.id}/wav/{urllib.parse.quote(probe)}?{q}")
        path = Path(path or f"{probe}-{self.id[:8]}.wav")
        path.write_bytes(data)
        return path

    def probes(self, path=None):
        """The run file's probe series as numpy arrays: {probe: {"t", "pressure", ...}}.
        Downloads the file first (to `path`, or a temporary file)."""
        if path is not None and Path(path).exists():
            return read_probes(path)
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            return read_probes(self.download(Path(path) if path else Path(tmp) / "run.mcap"))

    def dataframe(self, path=None):
        """The probes as one pandas DataFrame (columns `t`, `<probe>`), needs pandas."""
        import pandas as pd

        series = self.probes(path)
        frames = [pd.DataFrame({"t": s["t"], name: s["pressure"]}).set_index("t") for name, s in series.items()]
        return pd.concat(frames, axis=1) if frames else pd.DataFrame()

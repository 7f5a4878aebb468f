#!/usr/bin/env python3
"""The web page in a real browser: Debian's headless Chromium, driven over the DevTools
protocol (CDP) with nothing but `websockets`.

Reference: what a user does on `sphonic serve --token`'s page, and the run file the server
recorded. Measures and tolerances (exact): the sign-in form takes the token; the submit page
lists the bundled scenes and a broken scene's errors name their fields and lines; a submitted
run's probe samples arrive on the chart while it runs (the frame count rises before the run
ends) and, at the end, equal the run file's frame count; the run ends succeeded; the MCAP
downloaded through the page (a signed link from POST /v1/runs/{id}/links, which the Foxglove
link carries too) is byte for byte the server's file and opens in the Python `mcap` reader; the API reference page renders every operation of
/v1/openapi.json; no page raises a script error or a CSP violation.

    python3 tests/browser/web_page.py [--sphonic target/release/sphonic] [--out DIR]

Screenshots (a broken scene, the checked scene, the live run, the finished run and its
spectrum, the runs list, the API page) are
written to DIR (default: a temp folder), and listed at the end.
"""

import argparse
import base64
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

from mcap.reader import make_reader
from websockets.sync.client import connect

TOKEN = "browser-test-token"
SCENE = "sph-pulse-1d"


class Cdp:
    """One page's DevTools session: commands by id, events kept for whoever asks."""

    def __init__(self, ws):
        self.ws = ws
        self.next_id = 0
        self.events = []

    def call(self, method, timeout=60, **params):
        self.next_id += 1
        me = self.next_id
        self.ws.send(json.dumps({"id": me, "method": method, "params": params}))
        deadline = time.time() + timeout
        while True:
            left = deadline - time.time()
            if left <= 0:
                raise TimeoutError(f"CDP {method}: no answer in {timeout} s")
            m = json.loads(self.ws.recv(timeout=left))
            if m.get("id") == me:
                if "error" in m:
                    raise RuntimeError(f"CDP {method}: {m['error']}")
                return m.get("result", {})
            if "method" in m:
                self.events.append(m)

    def pump(self, seconds=0.05):
        """Collects events that arrived meanwhile."""
        try:
            while True:
                self.events.append(json.loads(self.ws.recv(timeout=seconds)))
        except TimeoutError:
            pass

    def js(self, expression, timeout=60):
        # In a block of its own: each call's `const`s are its own; the value is the last one.
        r = self.call("Runtime.evaluate", timeout=timeout, expression=f"{{{expression}\n}}",
                      awaitPromise=True, returnByValue=True)
        if "exceptionDetails" in r:
            raise RuntimeError(f"page script failed: {expression}\n{r['exceptionDetails']}")
        return r["result"].get("value")

    def wait(self, expression, what, timeout=60.0, interval=0.1):
        """The expression's value once it is truthy (a page still loading may throw)."""
        t0 = time.time()
        last = None
        while time.time() - t0 < timeout:
            try:
                v = self.js(expression)
                if v:
                    return v
            except RuntimeError as e:
                last = e
            self.pump(interval)
        raise TimeoutError(f"waited {timeout} s for {what} ({expression}); last error: {last}")

    def screenshot(self, path):
        data = self.call("Page.captureScreenshot", format="png", captureBeyondViewport=False)["data"]
        Path(path).write_bytes(base64.b64decode(data))
        print(f"  screenshot {path}")


def start_server(sphonic, data):
    proc = subprocess.Popen(
        [sphonic, "serve", "--bind", "127.0.0.1:0", "--data", str(data), "--token", TOKEN],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while time.time() - t0 < 30:
        line = proc.stdout.readline()
        m = re.search(r"http://127\.0\.0\.1:\d+", line or "")
        if m:
            return proc, m.group(0)
        if proc.poll() is not None:
            break
    proc.kill()
    raise SystemExit(f"sphonic serve did not start: {proc.stderr.read()}")


def start_browser(profile):
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if not chromium:
        raise SystemExit("no chromium on PATH (apt-get install chromium)")
    args = [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
            "--no-first-run", "--disable-background-networking", "--disable-component-update",
            "--disable-sync", "--disable-dev-shm-usage", f"--user-data-dir={profile}",
            "--remote-debugging-port=0", "--window-size=1280,1000", "about:blank"]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while time.time() - t0 < 60:
        line = proc.stderr.readline()
        m = re.search(r"DevTools listening on (ws://\S+)", line or "")
        if m:
            port = re.search(r":(\d+)/", m.group(1)).group(1)
            for _ in range(100):
                pages = json.load(urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list"))
                pages = [p for p in pages if p["type"] == "page"]
                if pages:
                    return proc, pages[0]["webSocketDebuggerUrl"]
                time.sleep(0.1)
        if proc.poll() is not None:
            break
    proc.kill()
    raise SystemExit(f"chromium did not start: {proc.stderr.read()}")


def problems(cdp):
    """Script errors, console errors and CSP reports the page raised."""
    out = []
    for e in cdp.events:
        if e["method"] == "Runtime.exceptionThrown":
            out.append(e["params"]["exceptionDetails"].get("exception", {}).get("description")
                       or e["params"]["exceptionDetails"]["text"])
        elif e["method"] == "Runtime.consoleAPICalled" and e["params"]["type"] == "error":
            out.append(" ".join(str(a.get("value", a.get("description"))) for a in e["params"]["args"]))
        elif e["method"] == "Log.entryAdded" and e["params"]["entry"]["level"] == "error":
            entry = e["params"]["entry"]
            # The 401 before signing in and the 422 of the broken scene are the flows under
            # test; a failed request is otherwise caught where the page shows it.
            if entry["source"] == "network" and re.search(r"status of (401|422)\b", entry["text"]):
                continue
            out.append(f"{entry['source']}: {entry['text']} {entry.get('url', '')}")
    return out


def get(url, path):
    req = urllib.request.Request(url + path, headers={"Authorization": f"Bearer {TOKEN}"})
    with urllib.request.urlopen(req) as r:
        return r.read()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sphonic", default="target/release/sphonic")
    ap.add_argument("--out", help="folder for the screenshots [default: a temp folder]")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="sphonic-browser-"))
    out = Path(args.out) if args.out else work / "screenshots"
    out.mkdir(parents=True, exist_ok=True)
    downloads = work / "downloads"
    downloads.mkdir()
    server, url = start_server(args.sphonic, work / "data")
    browser, page = start_browser(work / "profile")
    print(f"server {url}, browser {page}")
    try:
        with connect(page, max_size=None, open_timeout=30) as ws:
            run_page(Cdp(ws), url, out, downloads)
    finally:
        browser.kill()
        server.terminate()
        server.wait(timeout=30)
        browser.wait(timeout=30)
        if args.out:
            shutil.rmtree(work, ignore_errors=True)
    print(f"web page: ok (screenshots in {out})")
    if not args.out:
        print("  (pass --out to keep them elsewhere)")


def run_page(cdp, url, out, downloads):
    if True:  # noqa: one block, as in main()
        for domain in ["Page", "Runtime", "Log"]:
            cdp.call(f"{domain}.enable")
        cdp.call("Browser.setDownloadBehavior", behavior="allow", downloadPath=str(downloads),
                 eventsEnabled=True)

        # Sign in: the page loads without the token and asks for it.
        cdp.call("Page.navigate", url=url + "/")
        cdp.wait("!document.getElementById('login').hidden", "the sign-in form")
        cdp.js(f"document.getElementById('token').value = {json.dumps(TOKEN)};"
               "document.getElementById('login-form').requestSubmit(); true")
        cdp.wait("document.getElementById('login').hidden && !document.getElementById('view-submit').hidden",
                 "the submit page after signing in")

        # The bundled scenes are listed; a broken scene's errors name field and line.
        n = cdp.wait("document.querySelectorAll('#scene-pick option').length - 1", "the bundled scenes")
        print(f"  {n} bundled scenes listed")
        assert n >= 20, n
        cdp.js(f"const p = document.getElementById('scene-pick'); p.value = {json.dumps(SCENE)};"
               "p.dispatchEvent(new Event('change')); true")
        source = cdp.js("document.getElementById('scene-text').value")
        assert source.startswith("#") and f'name = "{SCENE}"' in source, source[:200]
        broken = re.sub(r"^duration = .*$", "duration = -1.0", source, count=1, flags=re.M)
        assert broken != source
        line = broken.split("\n").index("duration = -1.0") + 1
        cdp.js(f"const t = document.getElementById('scene-text'); t.value = {json.dumps(broken)};"
               "t.dispatchEvent(new Event('input')); document.getElementById('check').click(); true")
        err = cdp.wait("document.querySelector('#check-result .errors li')?.textContent", "the field errors")
        print(f"  broken scene: {err}")
        assert err.startswith(f"duration (line {line})"), err
        assert cdp.js("document.querySelector('#gutter .bad')?.textContent.trim()") == str(line)
        cdp.screenshot(out / "1-submit-errors.png")

        # The scene as bundled: checked (estimate shown), then submitted on sph-cpu.
        cdp.js("const p = document.getElementById('scene-pick'); p.dispatchEvent(new Event('change'));"
               "document.getElementById('backend').value = 'sph-cpu';"
               "document.getElementById('check').click(); true")
        title = cdp.wait("document.querySelector('#check-result h2')?.textContent", "the check result")
        assert title == f"Valid: {SCENE}", title
        cdp.screenshot(out / "2-submit-checked.png")
        cdp.js("document.getElementById('submit').click(); true")
        run_id = cdp.wait("(location.hash.match(/^#\\/runs\\/([0-9a-f-]{36})$/) || [])[1]", "the run page")
        print(f"  submitted run {run_id}")

        # Live: frames arrive on the chart before the run ends.
        live = cdp.wait("(() => { const s = document.getElementById('stream-state');"
                        " return !s.dataset.ended && +s.dataset.samples > 50 ? +s.dataset.samples : 0; })()",
                        "live samples while the run runs", timeout=120, interval=0.05)
        print(f"  {live} frames on the chart while running")
        cdp.screenshot(out / "3-run-live.png")
        cdp.wait("document.getElementById('stream-state').dataset.ended", "the end of the stream", timeout=300)
        state = cdp.wait("document.querySelector('#run-state .state')?.textContent", "the final state")
        frames = int(cdp.js("document.getElementById('stream-state').dataset.samples"))
        cdp.wait("!document.getElementById('run-download').hidden", "the download button")
        cdp.pump(0.5)
        cdp.screenshot(out / "4-run-finished.png")
        cdp.js("document.querySelector('input[name=plot][value=spectrum]').click(); true")
        cdp.pump(0.5)
        cdp.screenshot(out / "4b-run-spectrum.png")
        cdp.js("document.querySelector('input[name=plot][value=time]').click(); true")
        print(f"  run ended {state}; {frames} frames streamed")
        assert state == "succeeded", state

        # Download through the page: on a token server the button is a signed link
        # (POST /v1/runs/{id}/links), which also opens the run in Foxglove by URL.
        href = cdp.js("document.getElementById('run-download').getAttribute('href')")
        fox = cdp.js("document.getElementById('run-foxglove').href")
        print(f"  download link {href}")
        assert "signature=" in href, href
        assert "ds.url=" in fox and "signature%3D" in fox, fox
        cdp.js("document.getElementById('run-download').click(); true")
        t0 = time.time()
        files = []
        while time.time() - t0 < 60:
            files = [f for f in downloads.iterdir() if f.suffix == ".mcap"]
            if files and not any(downloads.glob("*.crdownload")):
                break
            cdp.pump(0.2)
        assert files, f"no MCAP downloaded to {downloads}: {list(downloads.iterdir())}"
        body = files[0].read_bytes()
        served = get(url, f"/v1/runs/{run_id}/result.mcap")
        print(f"  downloaded {files[0].name}: {len(body)} bytes (server {len(served)})")
        assert body == served, "the page's download differs from the server's file"
        probe_messages = 0
        topics = set()
        with open(files[0], "rb") as f:
            for _schema, channel, _message in make_reader(f).iter_messages():
                topics.add(channel.topic)
                if channel.topic.startswith("/probes/"):
                    probe_messages += 1
        probes = [t for t in topics if t.startswith("/probes/")]
        print(f"  the mcap reader: {probe_messages} probe messages on {len(probes)} topics")
        assert probe_messages == frames * len(probes), (probe_messages, frames, probes)

        # The runs page lists it, ended, with its backend.
        cdp.call("Page.navigate", url=url + "/#/runs")
        row = cdp.wait(f"document.querySelector('#runs tr[data-id=\"{run_id}\"]')?.textContent",
                       "the run in the runs list")
        print(f"  runs page: {row}")
        assert SCENE in row and "succeeded" in row and "sph-cpu" in row, row
        cdp.screenshot(out / "5-runs.png")

        # The API reference page renders every operation.
        doc = json.loads(urllib.request.urlopen(url + "/v1/openapi.json").read())
        ops = sum(1 for item in doc["paths"].values() for v in item if v in ("get", "post", "delete"))
        cdp.call("Page.navigate", url=url + "/docs/api")
        shown = cdp.wait("document.querySelectorAll('section.op h2').length", "the API reference")
        print(f"  API reference: {shown} operations shown, {ops} in the document")
        assert shown == ops, (shown, ops)
        cdp.screenshot(out / "6-api-reference.png")

        cdp.pump(0.3)
        bad = problems(cdp)
        assert not bad, f"the pages raised errors: {bad}"


if __name__ == "__main__":
    sys.exit(main())

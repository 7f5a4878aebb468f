#!/usr/bin/env python3
"""Every command the docs show, run (issue 19: "every command shown in docs is run by a test
or by CI").

Reference: README.md and docs/*.md as written. Measure: each command they show, found in
two places:

- fenced `sh` blocks (and blocks with no language): each line (a trailing `\\` joins the
  next) runs in bash, in the block's order, in one working directory that sees the
  repository's scenes/, api/ and deploy/;
- inline code that starts with `sphonic`, `cargo run`, `scripts/` or `python3 `;
- a whole scene in a `toml` block (one with `version = 1`): `sphonic check` must call it
  valid.

How each counts:

- **ran**: it exited 0 within --limit seconds;
- **started**: it was still running at --limit with no `error:` or panic on standard error
  (a study of an hour is checked to parse, find its scene and begin; then stopped);
- **served**: `sphonic serve` and `sphonic worker` are daemons: they run in the background
  until the block ends, each answering (serve: `GET /healthz` 200; a worker: its start-up
  line); after a block that starts a server, a run submitted to it must succeed (through its
  workers or, for `--workers none`, the block's `sphonic worker`s); then SIGTERM, exit 0;
- **flags**: a synopsis (`[--flag]`, `a|b`, placeholders such as SCENE), a name in prose
  (`sphonic serve`) or an inline fragment that the program refuses as incomplete (with
  its usage): its subcommand exists
  and every `--flag` it names is in that subcommand's `--help`;
- **elsewhere**: run by another CI stage or test, named in OTHERWISE with the text that
  stage holds (checked to be there); the Python commands run here with --venv;
- **by hand**: in MANUAL, with the reason no CI machine can run it.

`cargo run --release -- ARGS` runs as `sphonic ARGS` (the binary that builds), `DIR`
becomes a fresh directory, `/var/lib/sphonic` one too; a block that uses `$T` gets a
server with that token, `$ID` a run on it; `export` values with placeholders (`...`,
`PASSWORD`) come from the test's PostgreSQL and bucket (SPHONIC_TEST_DATABASE,
SPHONIC_TEST_STORE and the AWS_* that scripts/s3-up exports): without them that block is
skipped, or fails with --require-store. Tolerance: no command fails, and none is left
unaccounted for.

    python3 tests/docs/commands.py [--sphonic target/release/sphonic] [--limit 5] [--venv DIR]
        [--require-store] [--only docs/service]
"""
import argparse
import collections
import glob
import json
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

# A daemon a block started: serve (answers HTTP, takes a run) or worker.
Daemon = collections.namedtuple("Daemon", "port proc shown where log env is_serve")


def as_sphonic(cmd):
    """`cargo run --release -- ARGS` as `sphonic ARGS`, the binary that builds."""
    return re.sub(r"^cargo run --release -- ", "sphonic ", cmd)

# Commands another CI stage or test runs: (pattern, file, what that file holds).
OTHERWISE = [
    (r"^cargo test --release$", ".ci/run", 'stage "tests (README: cargo test --release)"'),
    (r"^createuser .*createdb", "scripts/postgres-up", '"$bin/createdb"'),
    # Without --venv (with it they run here, in that environment):
    (r"^python3 api/examples/client\.py", ".ci/run", "api/examples/client.py"),
    (r"^pip install \./api/python", ".ci/run", '"$venv/bin/pip" install --quiet --disable-pip-version-check "./api/python[plot]"'),
    (r"^docker compose", ".ci/run", "deploy/compose.yaml"),
    (r"^scripts/fuzz-scenes$", ".ci/run", "scripts/fuzz-scenes --runs"),
    (r"^scripts/postgres-up$", ".ci/run", "scripts/postgres-up"),
    (r"^scripts/s3-up$", ".ci/run", "scripts/s3-up"),
]
PYTHON = r"^(python3 |pip )"
# Commands whose flags are checked, not run: they change committed files.
FLAGS_ONLY = [r"^scripts/fuzz-scenes --merge$"]
# Commands no CI machine runs, and why.
MANUAL = [
    (r"^scripts/gpu-check$", "needs a hardware GPU (it runs the sph_gpu tests, which CI's "
     "test command runs on lavapipe, then 1M- and 8M-particle benchmarks)"),
    (r"^scripts/$", "a folder, not a command"),
]
PLACEHOLDER = re.compile(r"\b(SCENE|OUT|RUN|DIR|URL|ADDR|SIZE|CIDR|NAME|PATH|HZ|[A-Z])\b"
                         r"|…|\.\.|[\[\]|]|\bS\d|\bv\d")


def blocks_and_spans(path):
    """(line, kind, text) for each fenced block (kind 'block', text its lines) and each
    inline command (kind 'inline')."""
    text = open(path, encoding="utf-8").read()
    out = []
    for m in re.finditer(r"^( *)```(\w*)\n(.*?)^\1```", text, re.S | re.M):
        line = text.count("\n", 0, m.start()) + 2
        body = [ln[len(m.group(1)):] for ln in m.group(3).splitlines()]
        if m.group(2) in ("sh", "bash", ""):
            out.append((line, "block", body))
        elif m.group(2) == "toml" and re.search(r"^version = 1", m.group(3), re.M):
            out.append((line, "scene", "\n".join(body) + "\n"))
    prose = re.sub(r"^( *)```.*?^\1```", lambda m: "\n" * m.group(0).count("\n"), text,
                   flags=re.S | re.M)
    for m in re.finditer(r"`([^`]+)`", prose):
        span = " ".join(m.group(1).split())
        if re.match(r"(sphonic( |$)|cargo run|scripts/|python3 )", span):
            out.append((text.count("\n", 0, m.start()) + 1, "inline", span))
    return out


def logical_lines(body):
    """Commands of a block: `\\` joins lines; comments go."""
    cmds, cur = [], ""
    for raw in body:
        ln = re.sub(r"(^|\s)#.*$", "", raw).rstrip()
        if ln.endswith("\\"):
            cur += ln[:-1] + " "
            continue
        cur += ln
        if cur.strip():
            cmds.append(" ".join(cur.split()))
        cur = ""
    return cmds


class Harness:
    def __init__(self, args):
        self.args = args
        self.work = tempfile.mkdtemp(prefix="docs-commands-")
        for d in ("scenes", "api", "deploy", "scripts"):
            if os.path.exists(os.path.join(ROOT, d)):
                os.symlink(os.path.join(ROOT, d), os.path.join(self.work, d))
        bindir = os.path.join(self.work, "bin")
        os.makedirs(bindir)
        os.symlink(args.sphonic, os.path.join(bindir, "sphonic"))  # absolute (main)
        self.env = dict(os.environ)
        path = [bindir] + ([os.path.join(args.venv, "bin")] if args.venv else [])
        self.env["PATH"] = os.pathsep.join(path + [self.env["PATH"]])
        self.env.setdefault("XDG_RUNTIME_DIR", tempfile.gettempdir())
        self.daemons = []  # Daemon
        self.results = []  # (where, command, verdict, detail)
        self.n_dirs = 0
        self.help_cache = {}

    def fresh_dir(self, name):
        self.n_dirs += 1
        d = os.path.join(self.work, f"{name}-{self.n_dirs}")
        os.makedirs(d, exist_ok=True)
        return d

    def record(self, where, cmd, verdict, detail=""):
        self.results.append((where, cmd, verdict, detail))
        mark = "FAIL" if verdict == "failed" else "ok  "
        print(f"{mark} {verdict:9} {where}: {cmd}" + (f"  ({detail})" if detail else ""),
              flush=True)

    # ---- substitutions ------------------------------------------------------------
    def concrete(self, cmd):
        cmd = as_sphonic(cmd)
        cmd = re.sub(r"\bDIR\b", lambda _: self.fresh_dir("out"), cmd)
        cmd = cmd.replace("/var/lib/sphonic", self.fresh_dir("var-lib-sphonic"))
        return cmd

    # ---- flags against --help -----------------------------------------------------
    def help_of(self, prog, chain):
        key = (prog, tuple(chain))
        if key not in self.help_cache:
            p = subprocess.run([prog, *chain, "--help"], capture_output=True, text=True,
                               env=self.env, cwd=self.work, timeout=30)
            self.help_cache[key] = (p.returncode, p.stdout + p.stderr)
        return self.help_cache[key]

    def only_names(self, cmd):
        """`sphonic serve` in prose: a program and subcommands, no arguments."""
        words = cmd.split()
        if words[0] != "sphonic":
            return False
        return len(self.chain_of(self.args.sphonic, words[1:])) == len(words) - 1

    def chain_of(self, prog, words):
        chain = []
        for w in words:
            rc, text = self.help_of(prog, chain)
            commands = re.search(r"Commands:\n(.*?)(\n\n|$)", text, re.S)
            names = re.findall(r"^  (\S+)", commands.group(1), re.M) if commands else []
            if w not in names:
                break
            chain.append(w)
        return chain

    def check_flags(self, where, cmd):
        words = as_sphonic(cmd).replace("[", " ").replace("]", " ").replace("|", " ").split()
        prog = words[0]
        if prog == "sphonic":
            prog = self.args.sphonic
        elif prog.startswith("scripts/"):
            prog = os.path.join(ROOT, prog)
        else:
            return self.record(where, cmd, "failed", "no rule for this program")
        chain = self.chain_of(prog, words[1:])
        rc, text = self.help_of(prog, chain)
        if rc != 0:
            return self.record(where, cmd, "failed", f"`{' '.join(chain)} --help` exit {rc}")
        flags = set(re.findall(r"(?<![\w-])(--[a-z][\w-]*|-[a-zA-Z])(?=[\s=,]|$)", " ".join(words[1:])))
        missing = sorted(f for f in flags if not re.search(rf"(^|[\s,]){re.escape(f)}([\s,=<]|$)", text, re.M))
        if missing:
            return self.record(where, cmd, "failed", f"not in --help: {', '.join(missing)}")
        self.record(where, cmd, "flags", f"{len(flags)} flag(s) in `{' '.join(['sphonic' if words[0] == 'sphonic' else words[0], *chain])} --help`")

    # ---- daemons ------------------------------------------------------------------
    def port_of(self, argv):
        bind = None
        for i, a in enumerate(argv):
            if a == "--bind" and i + 1 < len(argv):
                bind = argv[i + 1]
            elif a.startswith("--bind="):
                bind = a.split("=", 1)[1]
        if bind is None:
            return 8080 if "serve" in argv else None
        return int(bind.rsplit(":", 1)[1])

    def start_daemon(self, where, shown, cmd, env):
        argv = shlex.split(cmd)
        while argv and re.match(r"^\w+=", argv[0]):
            k, v = argv.pop(0).split("=", 1)
            env = {**env, k: v}
        port = self.port_of(argv)
        for d in list(self.daemons):  # the same port: the doc's alternatives, one at a time
            if port is not None and d.port == port:
                self.stop(d)
        log = open(os.path.join(self.fresh_dir("daemon"), "log"), "w+")
        p = subprocess.Popen(argv, cwd=self.work, env=env, stdout=log, stderr=log,
                             start_new_session=True)
        is_serve = argv[1] == "serve"
        ready = "listening on" if is_serve else "sphonic worker"
        deadline = time.time() + 60
        while time.time() < deadline:
            log.seek(0)
            text = log.read()
            if ready in text or p.poll() is not None:
                break
            time.sleep(0.1)
        log.seek(0)
        text = log.read()
        if p.poll() is not None or ready not in text:
            self.record(where, shown, "failed", f"did not come up: {text[-400:]!r}")
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
            return None
        d = Daemon(port, p, shown, where, log, env, is_serve)
        self.daemons.append(d)
        if is_serve:
            code = self.http("GET", f"http://127.0.0.1:{port}/healthz", env)[0]
            if code != 200:
                self.record(where, shown, "failed", f"GET /healthz: {code}")
                self.stop(d)
                return None
        return d

    def http(self, method, url, env, body=None, ctype=None):
        req = urllib.request.Request(url, data=body, method=method)
        token = env.get("SPHONIC_TOKEN")
        if token:
            req.add_header("authorization", f"Bearer {token}")
        if ctype:
            req.add_header("content-type", ctype)
        try:
            with urllib.request.urlopen(req, timeout=30) as r:
                return r.status, r.read()
        except urllib.error.HTTPError as e:
            return e.code, e.read()
        except OSError as e:
            return None, str(e).encode()

    def a_run_succeeds(self, port, env):
        """POST lumped-triangle; its state within 60 s."""
        scene = open(os.path.join(ROOT, "scenes/lumped-triangle.toml"), "rb").read()
        code, body = self.http("POST", f"http://127.0.0.1:{port}/v1/runs", env, scene,
                               "application/toml")
        if code != 202:
            return f"POST /v1/runs: {code} {body[:200]!r}"
        rid = json.loads(body)["id"]
        deadline = time.time() + 60
        state = None
        while time.time() < deadline:
            code, body = self.http("GET", f"http://127.0.0.1:{port}/v1/runs/{rid}", env)
            state = json.loads(body).get("state") if code == 200 else code
            if state in ("succeeded", "failed", "cancelled", "interrupted"):
                break
            time.sleep(0.2)
        return None if state == "succeeded" else f"run {rid} ended {state}"

    def stop(self, d):
        port, p, cmd, where, log, env, _ = d
        self.daemons.remove(d)
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        if p.returncode != 0:
            log.seek(0)
            self.record(where, cmd, "failed", f"exit {p.returncode} on SIGTERM: {log.read()[-300:]!r}")
        else:
            self.record(where, cmd, "served", "answered, then exit 0 on SIGTERM")

    def end_block(self):
        for d in [d for d in self.daemons if d.is_serve]:
            why = self.a_run_succeeds(d.port, d.env)
            if why:
                self.record(d.where, d.shown, "failed", f"a run submitted to it: {why}")
            else:
                print(f"ok   run       {d.where}: a lumped-triangle run submitted to port {d.port} succeeded")
        for d in list(self.daemons):
            self.stop(d)

    # ---- one command --------------------------------------------------------------
    def lookup(self, cmd):
        for pat, file, needle in OTHERWISE:
            if self.args.venv and re.search(PYTHON, cmd):
                continue
            if re.search(pat, cmd):
                held = needle in open(os.path.join(ROOT, file), encoding="utf-8").read()
                return ("elsewhere" if held else "failed",
                        f"{file} holds {needle!r}" if held else f"{file} lacks {needle!r}")
        for pat, why in MANUAL:
            if re.search(pat, cmd):
                return "by hand", why
        return None

    def run_one(self, where, cmd, env, inline):
        found = self.lookup(cmd)
        if found:
            return self.record(where, cmd, *found)
        if cmd == "scripts/make-assets.py":
            return self.make_assets(where, cmd)
        if (inline and (PLACEHOLDER.search(cmd) or self.only_names(cmd))) \
                or any(re.search(p, cmd) for p in FLAGS_ONLY):
            return self.check_flags(where, cmd)
        shown, cmd = cmd, self.concrete(cmd)
        argv0 = shlex.split(cmd)
        while argv0 and re.match(r"^\w+=", argv0[0]):
            argv0 = argv0[1:]
        if argv0[:1] == ["sphonic"] and argv0[1:2] in (["serve"], ["worker"]) \
                and "--help" not in argv0:
            self.start_daemon(where, shown, cmd, env)
            return None
        t0 = time.time()
        p = subprocess.Popen(["bash", "-c", cmd], cwd=self.work, env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             start_new_session=True)
        try:
            out, err = p.communicate(timeout=self.args.limit)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            out, err = p.communicate()
            if re.search(r"(^|\s)error:|panicked", err, re.I):
                return self.record(where, shown, "failed", f"error within {self.args.limit} s: {err[-300:]!r}")
            return self.record(where, shown, "started", f"running at {self.args.limit} s, stopped")
        dt = time.time() - t0
        if p.returncode != 0 and inline and "Usage:" in err:
            return self.check_flags(where, shown)
        if p.returncode != 0:
            return self.record(where, shown, "failed", f"exit {p.returncode}: {(err or out)[-400:]!r}")
        self.record(where, shown, "ran", f"exit 0 in {dt:.1f} s")

    def check_scene(self, where, text):
        """A whole scene the docs show (a TOML block with `version = 1`) is valid."""
        path = os.path.join(self.fresh_dir("scene"), "scene.toml")
        open(path, "w", encoding="utf-8").write(text)
        p = subprocess.run([self.args.sphonic, "check", path], capture_output=True, text=True,
                           env=self.env, cwd=self.work, timeout=60)
        name = re.search(r'^name = "([^"]+)"', text, re.M)
        shown = f"the scene {name.group(1) if name else ''} (TOML) through sphonic check"
        if p.returncode != 0:
            return self.record(where, shown, "failed", f"exit {p.returncode}: {p.stderr[-400:]!r}")
        self.record(where, shown, "ran", p.stdout.splitlines()[0] if p.stdout else "valid")

    def make_assets(self, where, cmd):
        """The assets script writes the committed assets, byte for byte."""
        d = self.fresh_dir("assets")
        os.makedirs(os.path.join(d, "scenes/assets"))
        p = subprocess.run([sys.executable, os.path.join(ROOT, cmd)], cwd=d,
                           capture_output=True, text=True)
        if p.returncode != 0:
            return self.record(where, cmd, "failed", p.stderr[-300:])
        differ = [f for f in os.listdir(os.path.join(d, "scenes/assets"))
                  if open(os.path.join(d, "scenes/assets", f), "rb").read()
                  != open(os.path.join(ROOT, "scenes/assets", f), "rb").read()]
        if differ:
            return self.record(where, cmd, "failed", f"differ from the committed: {differ}")
        self.record(where, cmd, "ran", "wrote the committed scenes/assets byte for byte")

    # ---- a block ------------------------------------------------------------------
    def store_env(self):
        """Values for the docs' `export` placeholders, from the test's store."""
        db, store = os.environ.get("SPHONIC_TEST_DATABASE"), os.environ.get("SPHONIC_TEST_STORE")
        if not db or not store:
            return None
        return {"SPHONIC_DATABASE": db, "SPHONIC_STORE": store, "SPHONIC_TOKEN": "docs-token"}

    def run_block(self, where, cmds):
        env = dict(self.env)
        text = " ".join(cmds)
        if "$T" in text or "$ID" in text:
            env["T"] = "docs-token"
            fixture = f"sphonic serve --token {env['T']} --data DIR"
            d = self.start_daemon(where, f"(for $T and $ID) {fixture}", self.concrete(fixture),
                                  {**env, "SPHONIC_TOKEN": env["T"]})
            if d is None:
                return
            scene = open(os.path.join(ROOT, "scenes/lumped-triangle.toml"), "rb").read()
            code, body = self.http("POST", f"http://127.0.0.1:{d.port}/v1/runs", d.env, scene,
                                   "application/toml")
            env["ID"] = json.loads(body)["id"]
        # A block whose exports hold placeholders is a deployment: its database, bucket and
        # credentials all come from the test's.
        store_block = any(c.startswith("export ") and re.search(r"=\S*(\.\.\.|PASSWORD)", c)
                          for c in cmds)
        for i, cmd in enumerate(cmds):
            w = f"{where} (command {i + 1})"
            if cmd.startswith("export "):
                for k, v in re.findall(r"(\w+)=(\S+)", cmd[7:]):
                    if store_block and (k.startswith(("SPHONIC_", "AWS_"))):
                        given = self.store_env()
                        if given is None:
                            msg = "needs SPHONIC_TEST_DATABASE and SPHONIC_TEST_STORE"
                            if self.args.require_store:
                                self.record(w, cmd, "failed", msg)
                            else:
                                self.record(w, cmd, "skipped", msg + "; the rest of this block is skipped")
                            self.end_block()
                            return
                        # AWS_*: what scripts/s3-up exported.
                        v = given.get(k, os.environ.get(k, v))
                    env[k] = v
                self.record(w, cmd, "ran", "exported for the block")
                continue
            self.run_one(w, cmd, env, inline=False)
        self.end_block()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sphonic", default=os.path.join(ROOT, "target/release/sphonic"))
    ap.add_argument("--limit", type=float, default=5.0,
                    help="seconds a command runs before it counts as started (default 5)")
    ap.add_argument("--venv", help="a Python venv (with numpy) whose python3 and pip the "
                    "docs' Python commands use; without it they count as run elsewhere")
    ap.add_argument("--require-store", action="store_true",
                    help="fail, not skip, a block that needs PostgreSQL and a bucket")
    ap.add_argument("--only", help="only the docs files whose path contains this")
    args = ap.parse_args()
    # The commands run in a working folder of their own: paths given relative to here
    # (CI's ./target/release/sphonic) are made absolute first.
    sphonic = shutil.which(args.sphonic) if os.sep not in args.sphonic else args.sphonic
    if not sphonic or not os.path.isfile(sphonic):
        sys.exit(f"--sphonic {args.sphonic}: no such program (build it: cargo build --release)")
    args.sphonic = os.path.abspath(sphonic)
    if args.venv:
        args.venv = os.path.abspath(args.venv)
    h = Harness(args)
    t0 = time.time()
    files = ["README.md"] + sorted(glob.glob("docs/*.md", root_dir=ROOT))
    try:
        for f in files:
            if args.only and args.only not in f:
                continue
            for line, kind, item in blocks_and_spans(os.path.join(ROOT, f)):
                where = f"{f}:{line}"
                if kind == "block":
                    h.run_block(where, logical_lines(item))
                elif kind == "scene":
                    h.check_scene(where, item)
                else:
                    h.run_one(where, item, h.env, inline=True)
                    h.end_block()
    finally:
        for d in list(h.daemons):
            h.stop(d)
    counts = {}
    for r in h.results:
        counts[r[2]] = counts.get(r[2], 0) + 1
    print(f"{len(h.results)} commands in {len(files)} docs files, {time.time() - t0:.0f} s: "
          + ", ".join(f"{n} {k}" for k, n in sorted(counts.items())))
    failed = [r for r in h.results if r[2] == "failed"]
    for where, cmd, _, detail in failed:
        print(f"  failed: {where}: {cmd}\n          {detail}")
    shutil.rmtree(h.work, ignore_errors=True)
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()

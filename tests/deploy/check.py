#!/usr/bin/env python3
"""Checks the deploy files (deploy/) the way their tools would, and against sphonic itself.

- deploy/k8s/*.yaml validate against the Kubernetes API schemas (kubernetes-validate).
- deploy/compose.yaml parses as a Compose file: `docker compose config` where Compose is
  installed, else the Compose specification's JSON schema (check-jsonschema's copy).
- Every sphonic command line in them (compose commands, container args, the systemd
  ExecStart) is accepted by the built binary (`sphonic <args> --help`: clap refuses an
  unknown flag or value before it prints help).
- Each stop timeout matches its shutdown mode: `--on-shutdown finish` waits for the longest
  run (--max-run-hours, 24 h by default), `cancel` needs at least 30 s.
- The image: not root, a VOLUME, a HEALTHCHECK on /healthz, `serve --bind 0.0.0.0:8080`,
  the Vulkan loader and NVIDIA_DRIVER_CAPABILITIES with graphics; .dockerignore keeps
  target/ and .git/ out of the build context.

Usage: tests/deploy/check.py path/to/sphonic   (prints each check; exit 1 on a failure)
"""
import glob
import os
import re
import shlex
import shutil
import subprocess
import sys

import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
failures = []


def check(ok, what):
    print(("ok   " if ok else "FAIL ") + what)
    if not ok:
        failures.append(what)


def accepted(binary, args, where):
    r = subprocess.run([binary, *args, "--help"], capture_output=True, text=True)
    check(r.returncode == 0, f"{where}: sphonic {' '.join(args)} is accepted"
          + ("" if r.returncode == 0 else f" ({r.stderr.strip().splitlines()[-1] if r.stderr.strip() else r.returncode})"))


def flag(args, name, default=None):
    for i, a in enumerate(args):
        if a == name and i + 1 < len(args):
            return args[i + 1]
        if a.startswith(name + "="):
            return a.split("=", 1)[1]
    return default


def grace_ok(args, seconds, where, api_args=None):
    """A worker's longest run is its API node's --max-run-hours (`api_args`)."""
    mode = flag(args, "--on-shutdown", "cancel")
    hours = float(flag(api_args if api_args is not None else args, "--max-run-hours", "24"))
    need = hours * 3600 if mode == "finish" else 30
    check(seconds is not None and seconds >= need,
          f"{where}: stop timeout {seconds} s for --on-shutdown {mode} (needs ≥ {need:.0f} s)")


def duration_s(text):
    """Compose and systemd durations: 30s, 1h, 24h, 1h30m, 90 (seconds), infinity."""
    text = str(text).strip()
    if text == "infinity":
        return float("inf")
    if re.fullmatch(r"[0-9.]+", text):
        return float(text)
    units = {"h": 3600, "m": 60, "s": 1, "ms": 1e-3}
    total = 0.0
    for n, u in re.findall(r"([0-9.]+)\s*(ms|h|m|s)", text):
        total += float(n) * units[u]
    return total


def main():
    binary = os.path.abspath(sys.argv[1]) if len(sys.argv) > 1 else os.path.join(ROOT, "target/release/sphonic")
    os.chdir(ROOT)

    # Kubernetes.
    files = sorted(glob.glob("deploy/k8s/*.yaml"))
    r = subprocess.run(["kubernetes-validate", "--strict", *files], capture_output=True, text=True)
    print(r.stdout + r.stderr, end="")
    check(r.returncode == 0 and files, f"deploy/k8s: {len(files)} files validate (kubernetes-validate --strict)")
    kinds = []
    docs = [(p, d) for p in files for d in yaml.safe_load_all(open(p)) if d]
    api_args = next(c.get("args", []) for _, d in docs if d["kind"] == "Deployment"
                    for c in d["spec"]["template"]["spec"]["containers"] if c.get("args", [""])[0] == "serve")
    for path in files:
        for doc in yaml.safe_load_all(open(path)):
            if not doc:
                continue
            kinds.append(doc["kind"])
            if doc["kind"] != "Deployment":
                continue
            spec = doc["spec"]["template"]["spec"]
            for c in spec["containers"]:
                args = c.get("args", [])
                where = f"{path} {doc['metadata']['name']}"
                accepted(binary, args, where)
                if args and args[0] == "worker":
                    grace_ok(args, spec.get("terminationGracePeriodSeconds", 30), where, api_args)
                    # A pod's host name is not an address other pods resolve.
                    check("$(POD_IP)" in (flag(args, "--advertise") or ""),
                          f"{where}: relayed streams reach the pod (--advertise http://$(POD_IP):…)")
                    if "--gpu" in args:
                        gpus = c["resources"]["limits"].get("nvidia.com/gpu")
                        check(gpus == 1, f"{where}: one GPU per GPU worker (nvidia.com/gpu: {gpus})")
                if args and args[0] == "serve":
                    probes = {c.get("readinessProbe", {}).get("httpGet", {}).get("path"),
                              c.get("livenessProbe", {}).get("httpGet", {}).get("path")}
                    check(probes == {"/readyz", "/healthz"}, f"{where}: probes on /readyz and /healthz")
    for kind in ["Deployment", "Service", "ConfigMap", "Secret", "PodDisruptionBudget"]:
        check(kind in kinds, f"deploy/k8s has a {kind}")
    config = next((d for _, d in docs if d["kind"] == "ConfigMap"), {}).get("data", {})
    check(config.get("SPHONIC_STORE", "").startswith(("s3://", "gs://", "az://")),
          f"deploy/k8s: the run files go to a bucket (SPHONIC_STORE={config.get('SPHONIC_STORE')})")

    # Compose.
    compose = "deploy/compose.yaml"
    env = dict(os.environ, SPHONIC_TOKEN="t", POSTGRES_PASSWORD="p")
    docker = shutil.which("docker")
    has_compose = docker and subprocess.run([docker, "compose", "version"], capture_output=True).returncode == 0
    if has_compose:
        r = subprocess.run([docker, "compose", "-f", compose, "config", "--quiet"], capture_output=True, text=True, env=env)
        check(r.returncode == 0, f"{compose} parses (docker compose config) {r.stderr.strip()}")
    else:
        r = subprocess.run(["check-jsonschema", "--builtin-schema", "vendor.compose-spec", compose],
                           capture_output=True, text=True)
        print(r.stdout + r.stderr, end="")
        check(r.returncode == 0, f"{compose} matches the Compose specification's schema (no docker compose here)")
    doc = yaml.safe_load(open(compose))
    services = doc["services"]
    for name in ["api", "postgres", "minio", "cpu-worker", "gpu-worker"]:
        check(name in services, f"{compose} has the {name} service")
    store = (services.get("api", {}).get("environment") or {}).get("SPHONIC_STORE", "")
    endpoint = (services.get("api", {}).get("environment") or {}).get("AWS_ENDPOINT_URL", "")
    check(store.startswith("s3://") and "//minio:" in endpoint,
          f"{compose}: the run files go to the S3-compatible service ({store} at {endpoint})")
    api_cmd = services.get("api", {}).get("command", [])
    for name, svc in services.items():
        cmd = svc.get("command")
        if not cmd or not svc.get("image", "").startswith("sphonic"):
            continue
        accepted(binary, cmd, f"{compose} {name}")
        if cmd[0] == "worker":
            grace_ok(cmd, duration_s(svc.get("stop_grace_period", "10s")), f"{compose} {name}", api_cmd)
            # A container's host name is not its service's: other services resolve the latter.
            check(f"//{name}:" in (flag(cmd, "--advertise") or ""),
                  f"{compose} {name}: relayed streams reach it by its service name")
        for dep in svc.get("depends_on", {}):
            check(dep in services, f"{compose} {name} depends on an existing service ({dep})")

    # systemd.
    unit = open("deploy/sphonic.service").read()
    exec_start = re.search(r"^ExecStart=(.*)$", unit, re.M).group(1)
    args = shlex.split(exec_start)[1:]
    accepted(binary, args, "deploy/sphonic.service")
    stop = re.search(r"^TimeoutStopSec=(.*)$", unit, re.M)
    grace_ok(args, duration_s(stop.group(1)) if stop else 90, "deploy/sphonic.service")

    # The image.
    df = open("deploy/Dockerfile").read()
    final = df.split("\nFROM ")[-1]
    user = re.findall(r"^USER\s+(\S+)", final, re.M)
    check(user and user[-1] not in ("root", "0"), f"Dockerfile: runs as {user[-1] if user else 'root'}, not root")
    check(re.search(r"^VOLUME\s", final, re.M) is not None, "Dockerfile: a VOLUME for the data")
    check(re.search(r"^HEALTHCHECK .*\n?.*?/healthz", final, re.M) is not None, "Dockerfile: HEALTHCHECK on /healthz")
    cmd = re.search(r'^CMD\s+(\[.*\])', final, re.M)
    cmd = yaml.safe_load(cmd.group(1)) if cmd else []
    check(cmd[:3] == ["serve", "--bind", "0.0.0.0:8080"], f"Dockerfile: CMD {cmd}")
    accepted(binary, cmd, "Dockerfile CMD")
    check("libvulkan1" in final, "Dockerfile: the Vulkan loader (libvulkan1) in the runtime image")
    check(re.search(r"NVIDIA_DRIVER_CAPABILITIES=\S*graphics", final) is not None,
          "Dockerfile: NVIDIA_DRIVER_CAPABILITIES includes graphics (the Vulkan driver)")
    ignore = open(".dockerignore").read().split()
    check("target/" in ignore and ".git/" in ignore, ".dockerignore keeps target/ and .git/ out")

    if failures:
        print(f"\n{len(failures)} deploy check(s) failed")
        sys.exit(1)
    print("\ndeploy: every check passed")


if __name__ == "__main__":
    main()

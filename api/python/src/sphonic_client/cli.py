"""`sphonic-client`: the service from a shell.

    sphonic-client run SCENE [--backend B] [--out RUN.mcap] [--quiet]   submit, stream, download
    sphonic-client check SCENE [--backend B]
    sphonic-client status RUN_ID
    sphonic-client list [--state S] [--limit N]
    sphonic-client download RUN_ID [OUT.mcap]
    sphonic-client cancel RUN_ID
    sphonic-client scenes

SCENE is a file (TOML, or JSON by extension) or the name of a bundled scene. The server is
`--server` or `$SPHONIC_SERVER` (default http://127.0.0.1:8080), the token `--token` or
`$SPHONIC_TOKEN`. Exit status: 0 done (a run that succeeded), 1 a run that did not succeed,
2 usage, 3 an error answer of the server, 4 server unreachable.
"""

import argparse
import json
import sys

from .client import Client
from .errors import ProblemError, ServerUnreachable, StreamEnded


def _print_json(v):
    print(json.dumps(v, indent=2))


def cmd_run(client, a):
    run = client.submit(a.scene, backend=a.backend)
    print(f"submitted {run.info['scene']} as run {run.id} ({run.state})")
    n = 0
    for frame in run.stream(every=a.every):
        n += 1
        if not a.quiet and frame.seq % a.print_every == 0:
            values = ", ".join(f"{k} {v['pressure']:+.4e} Pa" for k, v in frame.probes.items() if v)
            print(f"  seq {frame.seq:>7}  t = {frame.t:.6f} s  {values}")
    state = run.info["state"]
    print(f"run ended {state}: {n} frames streamed" + (f", {run.skipped} skipped" if run.skipped else ""))
    if run.info.get("error"):
        print(f"  {run.info['error']}")
    if run.info.get("links", {}).get("result"):
        path = run.download(a.out)
        print(f"saved {path} ({path.stat().st_size} bytes)")
    return 0 if state == "succeeded" else 1


def cmd_check(client, a):
    r = client.check(a.scene, backend=a.backend)
    e = r["estimate"]
    print(f"{r['name']}: valid{'' if r['runnable'] else ', but over this server’s limits'}")
    print(f"  {e['elements']} {e['element_name']}, {e['steps']} steps of {e['dt']:.3e} s, about {e['seconds']:.1f} s")
    for w in r["warnings"]:
        print(f"  warning: {w}")
    for x in r["limit_errors"]:
        print(f"  limit: {x['path']}: {x['message']}")
    return 0 if r["runnable"] else 1


def cmd_status(client, a):
    _print_json(client.run(a.run_id).info)
    return 0


def cmd_list(client, a):
    for run in client.runs(state=a.state, limit=a.limit):
        p = run.info.get("progress") or {}
        frac = f"{100 * p['fraction']:.0f} %" if "fraction" in p else ""
        print(f"{run.id}  {run.state:<11} {frac:>5}  {run.info['scene']}  ({run.info.get('backend_used') or run.info['backend']})")
    return 0


def cmd_download(client, a):
    path = client.run(a.run_id).download(a.out)
    print(f"saved {path}")
    return 0


def cmd_cancel(client, a):
    info = client.run(a.run_id).cancel()
    print(f"run {a.run_id}: {info['state']}{' (stopping at its next step)' if info.get('cancel_requested') and info['state'] == 'running' else ''}")
    return 0


def cmd_scenes(client, a):
    for s in client.scenes():
        print(f"{s['name']:<28} {s['method']:<6} {s['dims']}-D  {s['description'][:70]}")
    return 0


def main(argv=None):
    ap = argparse.ArgumentParser(prog="sphonic-client", description="The sphonic service from a shell.")
    ap.add_argument("--server", default=None, help="default: $SPHONIC_SERVER, else http://127.0.0.1:8080")
    ap.add_argument("--token", default=None, help="default: $SPHONIC_TOKEN")
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("run", help="submit a scene, stream its probes, download the run file")
    p.add_argument("scene")
    p.add_argument("--backend", default="auto")
    p.add_argument("--out", help="run file [default: <scene>-<id>.mcap]")
    p.add_argument("--every", type=int, default=1, help="stream every n-th frame")
    p.add_argument("--print-every", type=int, default=2000, help="print every n-th frame")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(f=cmd_run)
    p = sub.add_parser("check", help="validate a scene and estimate its cost")
    p.add_argument("scene")
    p.add_argument("--backend", default="auto")
    p.set_defaults(f=cmd_check)
    p = sub.add_parser("status", help="a run's resource, as JSON")
    p.add_argument("run_id")
    p.set_defaults(f=cmd_status)
    p = sub.add_parser("list", help="runs, newest first")
    p.add_argument("--state")
    p.add_argument("--limit", type=int, default=20)
    p.set_defaults(f=cmd_list)
    p = sub.add_parser("download", help="save a run file")
    p.add_argument("run_id")
    p.add_argument("out", nargs="?")
    p.set_defaults(f=cmd_download)
    p = sub.add_parser("cancel", help="cancel a run")
    p.add_argument("run_id")
    p.set_defaults(f=cmd_cancel)
    p = sub.add_parser("scenes", help="the bundled scenes")
    p.set_defaults(f=cmd_scenes)
    a = ap.parse_args(argv)
    client = Client(a.server, token=a.token)
    try:
        return a.f(client, a)
    except ProblemError as e:
        print(f"sphonic-client: {e}", file=sys.stderr)
        return 3
    except (ServerUnreachable, StreamEnded) as e:
        print(f"sphonic-client: {e}", file=sys.stderr)
        return 4
    except (ValueError, OSError) as e:
        print(f"sphonic-client: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())

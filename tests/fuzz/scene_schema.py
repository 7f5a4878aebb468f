#!/usr/bin/env python3
"""Scenes generated from api/scene.schema.json, checked by the server (issue 20).

Reference: the schema's promise (its description): a scene it accepts validates, or is
refused only by a rule between fields, one of those the description lists. Measure: of N
scenes that hypothesis-jsonschema generates from the schema, posted to POST /v1/scenes/check
as JSON (and each also as TOML, which must get the same answer), how many are accepted,
how many are refused only by cross-field rules, and how many by anything else. Tolerance:
none of the last kind, no 5xx, and the same verdict for JSON and TOML.

    python3 tests/fuzz/scene_schema.py --server http://127.0.0.1:8080 [--examples 1000]

Needs hypothesis, hypothesis-jsonschema and tomli-w (pip). Prints the counts, and every
error that no cross-field rule covers, with the scene that got it.
"""
import argparse
import collections
import json
import os
import re
import sys
import urllib.error
import urllib.request

import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis_jsonschema import from_schema

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

# The schema description's cross-field rules, as the messages that report them.
CROSS_FIELD = [
    # points: one coordinate per dimension, inside the tube or the domain
    r"coordinates", r"give one coordinate", r"(tube|domain) is \d-D", r"components",
    r"lies outside", r"must exceed .* in every coordinate", r"dimension", r"\d-D",
    # domains, spacings and the limits
    r"spans? (less|fewer)", r"spacings?", r"exceeds the limit", r"limit of", r"at most",
    r"particles", r"cells", r"steps",
    # faces, walls and pistons for the dimensions and the method
    r"domain has no [xyz]-m(in|ax) face", r"take one fixed h", r"variable_h", r"absorb",
    # excitations and motions for the method; tables
    r"belongs to method", r"takes .*excitations", r"needs a tube", r"needs an? \[",
    r"sets its geometry in", r"must be greater than the previous value",
    r"values but \w+ has", r"give one per", r"required for a rarefaction",
    r"at or below −p", r"absolute pressure would be",
    # assets for a scene sent as text
    r"this scene came as text", r"reads a file beside a scene file",
    # media, exclusive pairs, names, accuracy
    r"differs from the scene medium", r"medium `", r"give either .* not both",
    r"give one of", r"is used twice", r"accuracy target", r"overlap", r"sph\.media need",
    r"damping zone", r"domain's whole extent", r"needs an ideal gas",
    r"a second temperature gradient", r"needs a scene of one medium",
    r"is required with linear springs", r"needs a density \(or a mass\)",
    r"is the piston's face", r"outside", r"positive-definite", r"not all zero",
    r"follows from its angular velocity", r"moves as its motion says",
    r"needs a first-principle wall",
]
PATTERN = re.compile("|".join(CROSS_FIELD))


def post(server, body, ctype):
    req = urllib.request.Request(server + "/v1/scenes/check", data=body, method="POST")
    req.add_header("content-type", ctype)
    try:
        with urllib.request.urlopen(req, timeout=30) as r:
            return r.status, json.load(r)
    except urllib.error.HTTPError as e:
        return e.code, json.load(e)


def strip_nulls(v):
    """TOML has no null: an absent key reads the same as null."""
    if isinstance(v, dict):
        return {k: strip_nulls(x) for k, x in v.items() if x is not None}
    if isinstance(v, list):
        return [strip_nulls(x) for x in v]
    return v


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--server", required=True)
    ap.add_argument("--examples", type=int, default=1000)
    ap.add_argument("--schema", default=os.path.join(ROOT, "api/scene.schema.json"))
    args = ap.parse_args()
    schema = json.load(open(args.schema))
    counts = collections.Counter()
    other = []
    mismatch = []

    @settings(max_examples=args.examples, suppress_health_check=list(HealthCheck),
              deadline=None, database=None)
    @given(from_schema(schema))
    def one(scene):
        status, body = post(args.server, json.dumps(scene).encode(), "application/json")
        counts["generated"] += 1
        if status >= 500:
            other.append((f"{status}: {body}", scene))
            return
        if status == 200 and body.get("valid"):
            counts["accepted"] += 1
            verdict = "accepted"
        else:
            errors = body.get("errors", [])
            loose = [e for e in errors if not PATTERN.search(e["message"])]
            if loose or not errors:
                counts["refused by a field rule"] += 1
                other.append((loose or body, scene))
                verdict = "other"
            else:
                counts["refused by cross-field rules only"] += 1
                verdict = "cross"
        try:
            toml = tomli_w.dumps(strip_nulls(scene)).encode()
        except Exception:
            return  # not TOML-able (a key TOML cannot write): JSON only
        t_status, t_body = post(args.server, toml, "application/toml")
        same = (t_status == 200 and t_body.get("valid")) == (verdict == "accepted")
        if not same:
            mismatch.append((status, t_status, t_body.get("errors"), scene))

    one()
    print(f"{counts['generated']} scenes generated from the schema: {counts['accepted']} "
          f"accepted, {counts['refused by cross-field rules only']} refused by cross-field "
          f"rules only, {counts['refused by a field rule']} refused otherwise; "
          f"{len(mismatch)} with another verdict as TOML")
    for errors, scene in other[:20]:
        print("  refused otherwise:", json.dumps(errors)[:400])
        print("    scene:", json.dumps(scene)[:600])
    for m in mismatch[:10]:
        print("  TOML verdict differs:", json.dumps(m)[:600])
    sys.exit(1 if other or mismatch else 0)


if __name__ == "__main__":
    main()

"""schemathesis hooks for sphonic's API (tests/fuzz/schemathesis.toml loads them).

- A TOML serializer: the API document describes an `application/toml` scene by the scene
  schema (the data the TOML holds), so generated scenes go out as TOML documents.
- A check for the scene routes: a schema-valid scene that the server refuses (422
  `invalid-scene`) must be refused only by the cross-field rules the scene schema's
  description lists (the same list tests/fuzz/scene_schema.py holds), never by a rule on one
  field, which the schema would then be missing.
"""
import json
import os
import sys

import schemathesis
import tomli_w

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from scene_schema import PATTERN, strip_nulls  # noqa: E402


def has_null(v):
    if v is None:
        return True
    if isinstance(v, dict):
        return any(has_null(x) for x in v.values())
    if isinstance(v, list):
        return any(has_null(x) for x in v)
    return False


@schemathesis.serializer("application/toml")
def toml_serializer(ctx, value):
    if isinstance(value, bytes):
        return value
    if isinstance(value, str):
        return value.encode("utf-8")
    meta = ctx.case.meta
    negative = meta is not None and not meta.generation.mode.is_positive
    if isinstance(value, dict) and negative and has_null(value):
        # TOML cannot say null: leaving the key out could make a wrong type (the case's
        # point) valid. Sent as JSON text, which is no TOML table.
        return json.dumps(value).encode("utf-8")
    if isinstance(value, dict):
        try:
            return tomli_w.dumps(strip_nulls(value)).encode("utf-8")
        except (TypeError, ValueError):
            pass
    # Not a TOML document (a negative case: a number, a list): sent as its JSON text, which
    # is not a TOML table either.
    return json.dumps(value).encode("utf-8")


@schemathesis.check
def scene_refusals_are_cross_field(ctx, response, case):
    """A positive scene refused with 422 invalid-scene names only cross-field rules."""
    meta = case.meta
    if meta is None or not meta.generation.mode.is_positive:
        return None
    if case.operation.path not in ("/v1/runs", "/v1/scenes/check") or response.status_code != 422:
        return None
    try:
        body = json.loads(response.content)
    except ValueError:
        raise AssertionError("a 422 without a JSON problem")
    if body.get("type") != "urn:sphonic:problem:invalid-scene":
        return None
    loose = [e for e in body.get("errors", []) if not PATTERN.search(e.get("message", ""))]
    if loose or not body.get("errors"):
        raise AssertionError(
            "a scene the schema accepts was refused by a rule on one field (the schema "
            f"should state it): {json.dumps(loose or body)[:500]}")
    return None

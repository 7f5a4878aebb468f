"""Independent reader check: the Python `mcap` package reads sphonic run files with CRC
validation and finds the contracted layout (DESIGN.md "MCAP layout").

Usage: python3 tests/interop/read_mcap.py RUN.mcap [RUN.mcap ...]
Exits non-zero, naming the file and the problem, when a file breaks the contract.
"""

import base64
import json
import sys

from mcap.reader import make_reader


def check(path):
    topics = {}
    probe_fields_ok = True
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None, "no summary section"
        assert summary.chunk_indexes, "no chunk indexes"
        for ci in summary.chunk_indexes:
            assert ci.compression == "zstd", f"chunk compression {ci.compression!r}, want zstd"
        for schema, channel, message in reader.iter_messages():
            assert channel.message_encoding == "json", channel.topic
            assert schema.encoding == "jsonschema", channel.topic
            body = json.loads(message.data)
            if channel.topic == "/field":
                assert schema.name == "foxglove.PointCloud", schema.name
                stamp = body["timestamp"]["sec"] * 1_000_000_000 + body["timestamp"]["nsec"]
                assert message.log_time == stamp, ("/field", message.log_time, stamp)
                points = len(base64.b64decode(body["data"])) // body["point_stride"]
                names = [f["name"] for f in body["fields"]]
                assert points > 0 and names[:4] == ["x", "y", "z", "pressure"], (points, names)
            elif channel.topic.startswith("/bodies/") and not channel.topic.endswith("/wrench"):
                assert schema.name == "foxglove.FrameTransform", schema.name
                stamp = body["timestamp"]["sec"] * 1_000_000_000 + body["timestamp"]["nsec"]
                assert message.log_time == stamp, (channel.topic, message.log_time, stamp)
                assert body["parent_frame_id"] == "sim", body["parent_frame_id"]
                assert channel.topic == "/bodies/" + body["child_frame_id"], body["child_frame_id"]
                q = body["rotation"]
                norm = sum(q[k] ** 2 for k in "xyzw")
                assert abs(norm - 1.0) < 1e-9, ("rotation is not a unit quaternion", q)
            else:
                assert message.log_time == round(body["t"] * 1e9), (channel.topic, message.log_time, body["t"])
            if channel.topic.endswith("/wrench"):
                assert schema.name == "sphonic.BodyWrench", schema.name
                assert all(k in body for k in ("force", "torque", "position", "velocity")), body
            if channel.topic.startswith("/probes/"):
                probe_fields_ok &= all(k in body for k in ("t", "pressure", "velocity"))
                assert isinstance(body["velocity"], list), "velocity must be an array"
            topics[channel.topic] = topics.get(channel.topic, 0) + 1
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        attachments = [a.name for a in reader.iter_attachments()]
    assert probe_fields_ok, "a probe message lacks t, pressure or velocity"
    assert any(t.startswith("/probes/") for t in topics), f"no /probes/ topic in {sorted(topics)}"
    assert "/diagnostics" in topics, "no /diagnostics topic"
    assert "scene" in metadata and "json" in metadata["scene"], "no scene metadata"
    json.loads(metadata["scene"]["json"])
    run = metadata.get("run", {})
    for key in ("sphonic_version", "method", "backend", "adapter", "outcome", "wall_time_s", "steps"):
        assert key in run, f"run metadata lacks {key}"
    assert attachments, "the scene file is not attached"
    scene = json.loads(metadata["scene"]["json"])
    for b in (scene.get("sph") or {}).get("bodies", []):
        for topic in ("/bodies/" + b["name"], "/bodies/" + b["name"] + "/wrench"):
            assert topics.get(topic, 0) > 0, f"body {b['name']!r} has no {topic} messages"
    counts = ", ".join(f"{t}: {n}" for t, n in sorted(topics.items()))
    print(f"{path}: ok (outcome {run['outcome']}; {counts}; attachments {attachments})")


def main():
    failed = 0
    for path in sys.argv[1:]:
        try:
            check(path)
        except Exception as e:  # report every file, then fail
            print(f"{path}: FAILED: {type(e).__name__}: {e}")
            failed += 1
    print(f"{len(sys.argv) - 1 - failed} passed, {failed} failed")
    return 1 if failed or len(sys.argv) < 2 else 0


if __name__ == "__main__":
    sys.exit(main())

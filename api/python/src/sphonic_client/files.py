"""Reading sphonic run files (MCAP) into numpy arrays."""

import json
from pathlib import Path

import numpy as np
from mcap.reader import make_reader


def read_probes(path):
    """Every `/probes/<name>` topic of a run file: {name: {"t": array, "pressure": array,
    and each other field of the message (`velocity` as an (n, 3) array, ...)}}, in time
    order. Chunk CRCs are checked."""
    series = {}
    with open(Path(path), "rb") as f:
        for _schema, channel, message in make_reader(f, validate_crcs=True).iter_messages():
            if not channel.topic.startswith("/probes/"):
                continue
            m = json.loads(message.data)
            s = series.setdefault(channel.topic[len("/probes/"):], {})
            for k, v in m.items():
                s.setdefault(k, []).append(v)
    return {name: {k: _array(v) for k, v in s.items()} for name, s in series.items()}


def _array(values):
    try:
        return np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        # A field that is null in some messages (or ragged) stays as Python objects.
        return np.asarray(values, dtype=object)


def read_metadata(path):
    """The run file's metadata records: {"scene": {...}, "run": {...}}."""
    with open(Path(path), "rb") as f:
        reader = make_reader(f)
        return {m.name: dict(m.metadata) for m in reader.iter_metadata()}

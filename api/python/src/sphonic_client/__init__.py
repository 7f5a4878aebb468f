"""sphonic_client: submit scenes to a sphonic server, stream their probes live, download and
read the runs.

    from sphonic_client import Client
    run = Client("http://127.0.0.1:8080").submit("lumped-open-tube")
    for frame in run.stream():          # live; resumes itself after a dropped connection
        print(frame.seq, frame.t, frame.pressure("near-end"))
    run.download("tube.mcap")
    series = run.probes("tube.mcap")    # {"near-end": {"t": array, "pressure": array, ...}}
"""

from .client import FINAL_STATES, Client, Frame, Run
from .errors import ProblemError, ServerUnreachable, SphonicError, StreamEnded
from .files import read_metadata, read_probes

__all__ = [
    "FINAL_STATES",
    "Client",
    "Frame",
    "ProblemError",
    "Run",
    "ServerUnreachable",
    "SphonicError",
    "StreamEnded",
    "read_metadata",
    "read_probes",
]
__version__ = "0.1.0"

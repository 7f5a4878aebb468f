"""The client's exceptions: a server's RFC 9457 problem, and a server that cannot be reached."""


class SphonicError(Exception):
    """Anything the client raises on purpose."""


class ServerUnreachable(SphonicError):
    """No answer from the server (not running, wrong URL, network down)."""

    def __init__(self, url, cause):
        super().__init__(f"cannot reach sphonic at {url}: {cause} (is `sphonic serve` running?)")
        self.url = url
        self.cause = cause


class ProblemError(SphonicError):
    """An error answer of the API (`application/problem+json`).

    `status`, `type` (`urn:sphonic:problem:<slug>`), `slug`, `title`, `detail` and
    `errors`: for scene errors, a list of `{"path": "probes[1].at", "message": ...}`, one
    per problem, each naming its field.
    """

    def __init__(self, status, problem, method="", path=""):
        self.status = status
        self.problem = problem
        self.type = problem.get("type", "")
        self.slug = self.type.rsplit(":", 1)[-1] if self.type else ""
        self.title = problem.get("title", "")
        self.detail = problem.get("detail", "")
        self.errors = problem.get("errors") or []
        self.method = method
        self.path = path
        lines = [f"{method} {path}: {status} {self.title}: {self.detail}".strip()]
        lines += [f"  - {e.get('path') or '(scene)'}: {e.get('message')}" for e in self.errors]
        super().__init__("\n".join(lines))

    @property
    def fields(self):
        """The field paths the problem names (empty for a problem that is not a scene's)."""
        return [e.get("path", "") for e in self.errors]


class StreamEnded(SphonicError):
    """The probe stream could not be resumed (the server kept closing it)."""

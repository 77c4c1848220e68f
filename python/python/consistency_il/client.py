"""A small pure-Python client of the ``consistency-il filter`` JSON Lines service (protocol
version 2, see ``docs/protocol.md``), for users who prefer a subprocess to the extension module.

    from consistency_il.client import FilterClient

    with FilterClient(encoder="context", settings={"admission": "consensus", "segment_len": 8}) as c:
        c.seed_demo(demo_states, demo_actions)
        out = c.filter_episode(states, actions, expert_flags)
        labels = dict(zip(out["indices"], out["actions"]))

Arrays may be numpy arrays or nested lists; responses are the service's JSON objects (dicts), with
actions as lists of rows. A request the service rejects raises :class:`ServiceError` carrying the
service's message; the service itself keeps running. Every error of this module is a
:class:`ServiceError`, which is a :class:`consistency_il.ConsistencyError` (so also a
``ValueError``): a request with NaN or ±Inf (refused before it is sent: the protocol carries finite
numbers only), a request on a closed client, a service that exits (the error carries its exit
status and the end of its stderr) and a request that gets no answer within ``timeout`` seconds
(:class:`ServiceTimeout`; default 60 s, ``None`` waits forever): the service is then stopped and
the client closed, since a late answer could no longer be matched to its request. Apart from the
package's own error type, this module uses only the standard library.
"""

import json
import math
import os
import queue
import subprocess
import threading

from ._core import ConsistencyError

PROTOCOL_VERSION = 2

#: Seconds a request waits for its answer unless ``FilterClient(timeout=...)`` says otherwise.
DEFAULT_TIMEOUT = 60.0

#: How much of the service's stderr an error quotes (its last characters).
_STDERR_TAIL = 4000


class ServiceError(ConsistencyError):
    """The service refused a request (nothing was changed), or could not be reached: closed client,
    exited service, non-finite input, no answer in time. A :class:`consistency_il.ConsistencyError`
    (a ``ValueError``)."""

    def __init__(self, message, line=None, request_id=None):
        super().__init__(message)
        self.line = line
        self.request_id = request_id


class ServiceTimeout(ServiceError):
    """No answer within the client's ``timeout``; the service was stopped and the client closed."""


def _plain(value):
    """numpy arrays (and scalars) as lists (and numbers); anything else unchanged."""
    tolist = getattr(value, "tolist", None)
    return tolist() if callable(tolist) else value


def _non_finite(value, path):
    """The path of the first NaN or ±Inf in a JSON-like value, or None."""
    if isinstance(value, float):
        return None if math.isfinite(value) else path
    if isinstance(value, dict):
        items = value.items()
    elif isinstance(value, (list, tuple)):
        items = enumerate(value)
    else:
        return None
    for key, item in items:
        found = _non_finite(item, f"{path}[{key!r}]" if isinstance(key, str) else f"{path}[{key}]")
        if found is not None:
            return found
    return None


def _pump(stream, put):
    """Calls ``put`` with each line of ``stream``, then with ``None`` at its end."""
    try:
        for line in iter(stream.readline, ""):
            put(line)
    except (OSError, ValueError):  # the stream was closed under the reader
        pass
    put(None)


class FilterClient:
    """One ``consistency-il filter`` subprocess, spoken to one request at a time.

    ``binary`` defaults to ``$CONSISTENCY_IL_BIN`` or ``consistency-il`` on PATH. ``rule`` and
    ``encoder`` are the ``--rule`` and ``--encoder`` flags; ``settings`` maps setting names to
    values, passed as ``--set NAME=VALUE`` (``{"consensus.radius": 1.0, "requery": "drop"}``);
    ``config`` is a TOML settings file. ``timeout`` is how many seconds each request waits for its
    answer (default :data:`DEFAULT_TIMEOUT`, 60 s; ``None``: no limit); the attribute of the same
    name can be changed between requests.
    """

    def __init__(self, binary=None, *, rule=None, encoder=None, settings=None, config=None, timeout=DEFAULT_TIMEOUT):
        binary = binary or os.environ.get("CONSISTENCY_IL_BIN", "consistency-il")
        args = [binary, "filter"]
        if config is not None:
            args += ["--config", str(config)]
        if rule is not None:
            args += ["--rule", rule]
        if encoder is not None:
            args += ["--encoder", encoder]
        for name, value in (settings or {}).items():
            if isinstance(value, bool):
                value = "true" if value else "false"
            elif isinstance(value, str):
                value = json.dumps(value)
            args += ["--set", f"{name}={value}"]
        self.timeout = timeout
        self._closed = False
        self._proc = subprocess.Popen(
            args, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, bufsize=1
        )
        # Both outputs are read by threads: responses wait on a queue (so a request can time out),
        # and stderr is drained as it comes (so the service never blocks on a full pipe, and an
        # error can quote it).
        self._lines = queue.Queue()
        self._stderr = []
        self._readers = [
            threading.Thread(target=_pump, args=(self._proc.stdout, self._lines.put), daemon=True),
            threading.Thread(target=_pump, args=(self._proc.stderr, self._stderr.append), daemon=True),
        ]
        for t in self._readers:
            t.start()
        self._next_id = 0

    def _stderr_tail(self):
        text = "".join(line for line in self._stderr if line is not None).strip()
        return text[-_STDERR_TAIL:] if text else "(nothing on stderr)"

    def _exited(self):
        """The error for a service that ended: its exit status and stderr."""
        try:
            code = self._proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            code = None
        self._readers[1].join(timeout=5)
        if code is None:
            status = "closed its output"
        elif code < 0:
            status = f"was killed by signal {-code}"
        else:
            status = f"exited with status {code}"
        self._shutdown()
        return ServiceError(f"the filter service {status}: {self._stderr_tail()}")

    def _shutdown(self):
        """Stops the service if it still runs and closes the pipes; the client is closed after."""
        self._closed = True
        if self._proc.poll() is None:
            try:
                self._proc.stdin.close()
            except OSError:
                pass
            try:
                self._proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        for stream in (self._proc.stdin, self._proc.stdout, self._proc.stderr):
            try:
                stream.close()
            except OSError:
                pass

    def request(self, op, **fields):
        """Sends one request and returns its response; raises :class:`ServiceError` for an error
        line, a closed client, an exited service or non-finite input, and :class:`ServiceTimeout`
        when no answer comes within ``timeout`` seconds."""
        if self._closed:
            raise ServiceError(f"the client is closed (request {op!r} not sent)")
        body = {"op": op, "id": self._next_id + 1, "version": PROTOCOL_VERSION}
        body.update({k: _plain(v) for k, v in fields.items() if v is not None})
        where = _non_finite(body, "request")
        if where is not None:
            raise ServiceError(f"{op}: {where} is not a finite number (NaN and ±Inf cannot be sent; nothing was sent)")
        self._next_id += 1
        request_id = self._next_id
        text = json.dumps(body, allow_nan=False) + "\n"
        try:
            self._proc.stdin.write(text)
            self._proc.stdin.flush()
        except (BrokenPipeError, OSError, ValueError):
            raise self._exited() from None
        try:
            line = self._lines.get(timeout=self.timeout)
        except queue.Empty:
            self._proc.kill()
            self._proc.wait()
            self._shutdown()
            raise ServiceTimeout(
                f"{op}: no answer from the filter service within {self.timeout} s; it was stopped and the client closed"
                f" (raise FilterClient(timeout=...) for longer requests). Its stderr: {self._stderr_tail()}",
                request_id=request_id,
            ) from None
        if line is None:
            raise self._exited()
        response = json.loads(line)
        if "error" in response and response.get("id") in (None, request_id):
            raise ServiceError(response["error"], response.get("line"), request_id)
        if response.get("id") != request_id:
            raise ServiceError(f"response out of order: expected id {request_id}, got {response.get('id')!r}")
        return response

    def insert(self, states, actions, embedding=None, rewards=None, contexts=None):
        """Stores a trusted segment; returns ``{"stored_as": id, "memory_size": n, ...}``."""
        return self.request("insert", states=states, actions=actions, embedding=embedding, rewards=rewards, contexts=contexts)

    def decide(self, states, actions, embedding=None, rewards=None, contexts=None, admit=False):
        """Decides a segment (with ``admit``: resolves and stores it too)."""
        return self.request(
            "decide", states=states, actions=actions, embedding=embedding, rewards=rewards, contexts=contexts, admit=admit
        )

    def seed_demo(self, states, actions, rewards=None, contexts=None):
        """Stores a bootstrap demo in windows of ``segment_len`` steps."""
        return self.request("seed_demo", states=states, actions=actions, rewards=rewards, contexts=contexts)

    def filter_episode(self, states, actions, expert, rewards=None, contexts=None):
        """Filters an episode; returns ``indices``, ``actions``, ``changed``, ``blocks``, ``stats``."""
        return self.request(
            "filter_episode", states=states, actions=actions, expert=expert, rewards=rewards, contexts=contexts
        )

    def save(self, path):
        """Writes the memory snapshot to ``path`` (on the service's machine)."""
        return self.request("save", path=os.fspath(path))

    def load(self, path):
        """Replaces the memory with the snapshot at ``path``."""
        return self.request("load", path=os.fspath(path))

    def stats(self):
        """Memory size, decision and filter counts, settings and protocol version."""
        return self.request("stats")

    def close(self):
        """Ends the service (closes its input) and waits for it. Requests after this raise
        :class:`ServiceError`; closing twice is harmless."""
        if not self._closed:
            self._shutdown()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

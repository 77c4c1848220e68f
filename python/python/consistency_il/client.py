"""A small pure-Python client of the ``consistency-il filter`` JSON Lines service (protocol
version 2, see ``docs/protocol.md``), for users who prefer a subprocess to the extension module.

    from consistency_il.client import FilterClient

    with FilterClient(encoder="context", settings={"admission": "consensus", "segment_len": 8}) as c:
        c.seed_demo(demo_states, demo_actions)
        out = c.filter_episode(states, actions, expert_flags)
        labels = dict(zip(out["indices"], out["actions"]))

Arrays may be numpy arrays or nested lists; responses are the service's JSON objects (dicts), with
actions as lists of rows. A request the service rejects raises :class:`ServiceError` carrying the
service's message; the service itself keeps running. This module uses only the standard library.
"""

import json
import os
import subprocess

PROTOCOL_VERSION = 2


class ServiceError(ValueError):
    """The service answered a request with an error line (nothing was changed)."""

    def __init__(self, message, line=None, request_id=None):
        super().__init__(message)
        self.line = line
        self.request_id = request_id


def _plain(value):
    """numpy arrays (and scalars) as lists (and numbers); anything else unchanged."""
    tolist = getattr(value, "tolist", None)
    return tolist() if callable(tolist) else value


class FilterClient:
    """One ``consistency-il filter`` subprocess, spoken to one request at a time.

    ``binary`` defaults to ``$CONSISTENCY_IL_BIN`` or ``consistency-il`` on PATH. ``rule`` and
    ``encoder`` are the ``--rule`` and ``--encoder`` flags; ``settings`` maps setting names to
    values, passed as ``--set NAME=VALUE`` (``{"consensus.radius": 1.0, "requery": "drop"}``);
    ``config`` is a TOML settings file.
    """

    def __init__(self, binary=None, *, rule=None, encoder=None, settings=None, config=None):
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
        self._proc = subprocess.Popen(
            args, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, bufsize=1
        )
        self._next_id = 0

    def request(self, op, **fields):
        """Sends one request and returns its response; raises ServiceError for an error line."""
        self._next_id += 1
        request_id = self._next_id
        body = {"op": op, "id": request_id, "version": PROTOCOL_VERSION}
        body.update({k: _plain(v) for k, v in fields.items() if v is not None})
        try:
            self._proc.stdin.write(json.dumps(body) + "\n")
            self._proc.stdin.flush()
            line = self._proc.stdout.readline()
        except BrokenPipeError:
            line = ""
        if not line:
            raise ServiceError(f"the filter service exited: {self._proc.stderr.read().strip()}")
        response = json.loads(line)
        if response.get("id") != request_id:
            raise ServiceError(f"response out of order: expected id {request_id}, got {response.get('id')!r}")
        if "error" in response:
            raise ServiceError(response["error"], response.get("line"), request_id)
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
        """Ends the service (closes its input) and waits for it."""
        if self._proc.poll() is None:
            self._proc.stdin.close()
            self._proc.wait(timeout=10)
        for stream in (self._proc.stdout, self._proc.stderr):
            stream.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

"""The JSON Lines protocol against its checked-in JSON Schemas (docs/protocol/schemas), on the real
`consistency-il filter` binary: a session that uses every op, plus rejected lines."""

import json
import subprocess

import numpy as np
import pytest

from conftest import REPO

jsonschema = pytest.importorskip("jsonschema")
referencing = pytest.importorskip("referencing")

SCHEMAS = REPO / "docs" / "protocol" / "schemas"
OPS = ["insert", "decide", "seed_demo", "filter_episode", "save", "load", "stats"]


@pytest.fixture(scope="module")
def validators():
    schemas = {p.stem: json.loads(p.read_text()) for p in SCHEMAS.glob("*.json")}
    registry = referencing.Registry().with_resources(
        (s["$id"], referencing.Resource.from_contents(s)) for s in schemas.values()
    )
    for s in schemas.values():
        jsonschema.Draft202012Validator.check_schema(s)
    assert {f"request.{op}" for op in OPS} | {f"response.{op}" for op in OPS} | {"response.error"} <= set(schemas)
    return {name: jsonschema.Draft202012Validator(s, registry=registry) for name, s in schemas.items()}


def serve(binary, lines, *args):
    text = "\n".join(l if isinstance(l, str) else json.dumps(l) for l in lines) + "\n"
    done = subprocess.run([binary, "filter", *args], input=text, capture_output=True, text=True, timeout=60, check=True)
    return [json.loads(l) for l in done.stdout.splitlines()]


def session(tmp_path):
    states = [[t * 0.1, 1.0] for t in range(24)]
    jitter = [[0.5]] * 4 + [[float(t % 2)] for t in range(8)] + [[0.5]] * 2
    expert = [False] * 4 + [True] * 8 + [False, True]
    snapshot = str(tmp_path / "memory.json")
    return [
        {"op": "stats", "id": "s0"},
        {"op": "seed_demo", "states": states, "actions": [[0.5]] * 24, "version": 2},
        {"op": "insert", "states": states[:4], "actions": [[0.5]] * 4, "rewards": [0, 0, 0, 1], "id": {"k": [1]}},
        {"op": "insert", "states": states[:4], "actions": [[0.5]] * 4, "contexts": [[0.0, 1.0]] * 4},
        {"op": "decide", "states": states[:4], "actions": [[0.5], [0.5], [-1.0], [0.5]], "id": "correct"},
        {"op": "decide", "states": states[:4], "actions": [[0.5]] * 4, "id": "keep"},
        {"op": "decide", "states": states[:4], "actions": [[0.0], [1.0], [0.0], [1.0]], "admit": True, "id": "requery"},
        {"op": "decide", "states": states[:4], "actions": [[3.0]] * 4, "admit": True, "id": "discard"},
        {"op": "filter_episode", "states": states[:14], "actions": jitter, "expert": expert, "id": "episode"},
        {"op": "save", "path": snapshot},
        {"op": "load", "path": snapshot},
        {"op": "stats"},
    ]


BAD = [
    "not json",
    '{"op":"fly"}',
    '{"op":"insert","states":[[0,1]],"actions":[[1]],"bogus":1,"id":3}',
    '{"op":"decide","states":[[0,1],[0]],"actions":[[1],[1]]}',
    '{"op":"stats","version":1}',
    '{"op":"load","path":"/nonexistent/snapshot.json"}',
    '{"op":"filter_episode","states":[[0,1]],"actions":[[1]],"expert":[true,false]}',
]


def test_every_request_and_response_matches_its_schema(cli_binary, validators, tmp_path):
    lines = session(tmp_path)
    out = serve(cli_binary, lines + BAD, "--rule", "consensus", "--encoder", "context", "--set", "segment_len=4", "--set", "consensus.noise_kappa=0")
    assert len(out) == len(lines) + len(BAD)
    kinds = set()
    for request, response in zip(lines, out):
        op = request["op"]
        validators[f"request.{op}"].validate(request)
        assert "error" not in response, response
        validators[f"response.{op}"].validate(response)
        if "id" in request:
            assert response["id"] == request["id"]
        kinds.update(b["decision"]["decision"] for b in response.get("blocks", []) if b["decision"])
        if op == "decide":
            kinds.add(response["decision"])
    assert kinds == {"keep", "correct", "requery", "discard"}, kinds
    for number, response in enumerate(out[len(lines):], start=len(lines) + 1):
        validators["response.error"].validate(response)
        assert response["line"] == number
    assert out[len(lines) + 2]["id"] == 3
    # A response that breaks its schema is caught (the schemas are not vacuous).
    by_id = {r["id"]: r for r in out if isinstance(r.get("id"), str)}
    for kind in ("correct", "keep", "requery", "discard"):
        assert by_id[kind]["decision"] == kind
    broken = dict(by_id["correct"], proposal=[0.5, 0.5])
    broken["decision"] = "requery"
    broken["outliers"] = [0]
    with pytest.raises(jsonschema.ValidationError):
        validators["response.decide"].validate(broken)
    with pytest.raises(jsonschema.ValidationError):
        validators["response.filter_episode"].validate(dict(by_id["episode"], actions=[0.5, 0.5]))


def test_actions_are_rows_everywhere(cli_binary, tmp_path):
    out = serve(cli_binary, session(tmp_path), "--rule", "consensus", "--encoder", "context", "--set", "segment_len=4", "--set", "consensus.noise_kappa=0")
    by_id = {r["id"]: r for r in out if isinstance(r.get("id"), str)}
    correct, requery, episode = by_id["correct"], by_id["requery"], by_id["episode"]
    assert correct["replacement"] == [[0.5]] and np.asarray(correct["actions"]).shape == (4, 1)
    for field in (requery["proposal"], requery["actions"], requery["evidence"]["consensus"]):
        assert np.asarray(field).shape == (4, 1)
    assert np.asarray(episode["actions"]).shape == (len(episode["indices"]), 1)
    assert np.asarray(episode["blocks"][0]["decision"]["proposal"]).shape == (4, 1)


def test_the_help_names_the_ops_and_defaults(cli_binary):
    text = subprocess.run([cli_binary, "filter", "--help"], capture_output=True, text=True, check=True).stdout
    for op in OPS:
        assert f"`{op}`" in text, op
    for setting in ("admission = \"consensus\"", "encoder = \"none\"", "requery = \"proposal\"", "segment_len = 8", "[rule]", "[consensus]"):
        assert setting in text, setting

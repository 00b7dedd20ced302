"""DecisionRecord: JSON round trip, JSON lines, versioning, hashes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tograsp.core.decision_record import (
    DecisionRecord,
    FinalGrasp,
    StageRecord,
    append_jsonl,
    observation_hashes,
    read_jsonl,
)
from tograsp.core.errors import FileFormatError, InputError
from tograsp.core.records import Decision


def _record(observation, **kwargs) -> DecisionRecord:
    decision = Decision((2, 1), 2, "keep opening clear", "side", "top-down blocks", "rule")
    pre = np.eye(4)
    pre[2, 3] = 0.1
    stages = (
        StageRecord("parse", "rule", 0.01, {"action": "pour"}),
        StageRecord("critic", "vlm:test", 0.5, {"decision": decision}, prompts=("pick one",),
                    raw_replies=("not json",), fallback_reason="reply was not JSON"),
    )
    return DecisionRecord("pour from the mug", observation_hashes(observation, "pour from the mug"),
                          {"critic": {"enabled": True, "max_ids": np.int64(8)}}, stages,
                          FinalGrasp(2, np.eye(4), pre, 0.05), **kwargs)


def test_json_round_trip(observation):
    record = _record(observation)
    data = json.loads(json.dumps(record.to_json()))
    again = DecisionRecord.from_json(data)
    assert again.record_id == record.record_id
    assert again.stage("critic").raw_replies == ("not json",)
    assert again.stage("critic").output["decision"]["ranked_ids"] == [2, 1]
    assert again.fallbacks == {"critic": "reply was not JSON"}
    assert again.timings_s == {"parse": 0.01, "critic": 0.5}
    np.testing.assert_array_equal(again.final_grasp.T_base_from_pregrasp, record.final_grasp.T_base_from_pregrasp)
    assert again.config == {"critic": {"enabled": True, "max_ids": 8}}


def test_jsonl_append_and_read(tmp_path, observation):
    path = tmp_path / "records" / "decisions.jsonl"
    first, second = _record(observation), _record(observation, notes=("second",))
    append_jsonl(path, first)
    append_jsonl(path, second)
    assert len(path.read_text().splitlines()) == 2
    read = list(read_jsonl(path))
    assert [r.record_id for r in read] == [first.record_id, second.record_id]
    assert read[1].notes == ("second",)


def test_hashes_change_with_input(observation, K):
    from tograsp.core.observation import Observation

    depth = observation.depth_m.copy()
    depth[5, 5] += 0.001
    other = Observation(observation.rgb, depth, K)
    a, b = observation_hashes(observation), observation_hashes(other)
    assert a["rgb"] == b["rgb"] and a["depth_m"] != b["depth_m"]
    assert len(a["K"]) == 64


def test_bad_lines_and_versions(tmp_path, observation):
    path = tmp_path / "bad.jsonl"
    path.write_text('{"version": 1\n')
    with pytest.raises(FileFormatError, match="bad.jsonl:1"):
        list(read_jsonl(path))
    data = _record(observation).to_json()
    data["version"] = 99
    with pytest.raises(FileFormatError, match="version"):
        DecisionRecord.from_json(data)
    del data["stages"]
    data["version"] = 1
    with pytest.raises(FileFormatError, match="stages"):
        DecisionRecord.from_json(data)


def test_stage_record_validation():
    with pytest.raises(InputError, match="duration_s"):
        StageRecord("parse", "rule", -1.0)
    with pytest.raises(TypeError, match="to_jsonable"):
        StageRecord("parse", "rule", 0.0, {"x": object()})
    with pytest.raises(InputError, match="T_base_from_grasp"):
        FinalGrasp(1, np.zeros((4, 4)), np.eye(4), 0.05)

"""The topic table and its schemas."""

from __future__ import annotations

import json

from dime_cli.episodes import schema as S
from dime_cli.episodes.recorder import EpisodeMeta


def test_every_topic_has_a_named_object_schema_whose_required_fields_exist():
    for topic in S.TOPICS.values():
        sch = json.loads(topic.schema_bytes())
        assert sch == topic.schema and sch["type"] == "object"
        assert topic.schema_name.startswith(("foxglove.", "dime.")), topic.name
        assert set(sch.get("required", [])) <= set(sch["properties"]), topic.name


def test_well_known_schemas_are_used_where_foxglove_has_one():
    names = {t.name: t.schema_name for t in S.TOPICS.values()}
    assert names[S.CAMERA] == names[S.ROBOT_IMAGE] == "foxglove.CompressedImage"
    assert names[S.TF] == "foxglove.FrameTransforms" and names[S.LANDMARKS_OVERLAY] == "foxglove.ImageAnnotations"
    assert S.COMPRESSED_IMAGE["properties"]["data"]["contentEncoding"] == "base64"


def test_the_episode_record_has_exactly_the_documented_keys():
    rec = EpisodeMeta(task="spin", seed=4).record("9.9")
    assert set(rec) == set(S.EPISODE_KEYS)
    assert all(isinstance(v, str) for v in rec.values()) and rec["software_version"] == "9.9"
    assert rec["seed"] == "4" and rec["filter_threshold_m"] == "0.02" and rec["transition_hz"] == "5.0"

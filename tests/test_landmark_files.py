"""Landmark file formats: round trips, exact errors, the shared Holistic sequences with their real dropouts."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dime_cli.errors import DimeError
from dime_cli.perception.landmark_files import (
    hands_sequence_to_landmarks,
    holistic_to_landmarks,
    load_jsonl_landmarks,
    load_npy_landmarks,
    save_landmarks,
)


def _landmarks(n: int) -> np.ndarray:
    return np.random.default_rng(1).uniform(0, 1, (n, 21, 3))


@pytest.mark.parametrize("suffix", [".npy", ".jsonl"])
def test_round_trip_keeps_no_hand_rows(tmp_path: Path, suffix: str) -> None:
    lm = _landmarks(4)
    lm[1] = np.nan
    path = save_landmarks(tmp_path / f"hand{suffix}", lm)
    back = load_npy_landmarks(path) if suffix == ".npy" else load_jsonl_landmarks(path)[0]
    assert np.isnan(back[1]).all() and not np.isnan(back[[0, 2, 3]]).any()
    assert np.allclose(back[[0, 2, 3]], lm[[0, 2, 3]], atol=1e-6)


def test_npy_errors_name_the_file(tmp_path: Path) -> None:
    np.save(tmp_path / "flat.npy", np.zeros((5, 63)))
    with pytest.raises(DimeError) as err:
        load_npy_landmarks(tmp_path / "flat.npy")
    assert str(err.value) == f"{tmp_path / 'flat.npy'}: expected landmarks of shape (T, 21, 3), got (5, 63)"
    partial = _landmarks(3)
    partial[2, 5, 0] = np.nan
    np.save(tmp_path / "partial.npy", partial)
    with pytest.raises(DimeError, match=r"partial\.npy: frame 2 is partly NaN"):
        load_npy_landmarks(tmp_path / "partial.npy")
    huge = _landmarks(3)
    huge[1, 0, 0] = 1e6
    np.save(tmp_path / "huge.npy", huge)
    with pytest.raises(DimeError, match=r"huge\.npy: frame 1 has landmarks outside \+-10"):
        load_npy_landmarks(tmp_path / "huge.npy")
    (tmp_path / "text.npy").write_text("hello")
    with pytest.raises(DimeError, match=r"text\.npy: not a readable \.npy array"):
        load_npy_landmarks(tmp_path / "text.npy")
    with pytest.raises(DimeError, match=r"absent\.npy: no such landmark file"):
        load_npy_landmarks(tmp_path / "absent.npy")
    np.save(tmp_path / "ints.npy", np.zeros((2, 21, 3), dtype=np.int32))
    with pytest.raises(DimeError, match="expected floating-point landmarks, got dtype int32"):
        load_npy_landmarks(tmp_path / "ints.npy")


def test_jsonl_errors_name_the_line(tmp_path: Path) -> None:
    good = json.dumps({"t": 0.0, "landmarks": _landmarks(1)[0].tolist()})
    cases = {
        "not json": r":2: not valid JSON",
        json.dumps({"t": 1.0}): r':2: expected an object with "landmarks"',
        json.dumps({"landmarks": [[0, 0, 0]] * 20}): r':2: "landmarks" must be 21 \[x, y, z\] triples, got shape',
        json.dumps({"landmarks": [["a", 0, 0]] * 21}): r':2: "landmarks" must be 21 \[x, y, z\] triples of numbers',
        json.dumps({"t": "soon", "landmarks": None}): r':2: "t" must be a number of seconds',
    }
    for i, (line, message) in enumerate(cases.items()):
        path = tmp_path / f"case{i}.jsonl"
        path.write_text(good + "\n" + line + "\n")
        with pytest.raises(DimeError, match=f"case{i}.jsonl{message}"):
            load_jsonl_landmarks(path)
    backwards = tmp_path / "backwards.jsonl"
    backwards.write_text(good.replace('"t": 0.0', '"t": 5.0') + "\n" + good + "\n")
    with pytest.raises(DimeError, match='"t" must not decrease'):
        load_jsonl_landmarks(backwards)
    (tmp_path / "blank.jsonl").write_text("\n\n")
    with pytest.raises(DimeError, match=r"blank\.jsonl: holds no frames"):
        load_jsonl_landmarks(tmp_path / "blank.jsonl")


def test_jsonl_without_times(tmp_path: Path) -> None:
    path = tmp_path / "untimed.jsonl"
    path.write_text(json.dumps({"landmarks": None}) + "\n" + json.dumps({"landmarks": None}) + "\n")
    lm, stamps = load_jsonl_landmarks(path)
    assert lm.shape == (2, 21, 3) and np.isnan(lm).all() and stamps is None


def test_shared_sequences_dropouts(shared_dir: Path) -> None:
    """Real dropouts: forward_7's right hand is missing in exactly one frame; right_5 has no left hand."""
    seq_dir = shared_dir / "data" / "hands" / "sequences"
    raw = np.load(seq_dir / "forward_7.npy")
    right = hands_sequence_to_landmarks(seq_dir / "forward_7.npy", "right")
    dropped = np.isnan(right).all(axis=(1, 2))
    assert dropped.sum() == 1
    assert np.all(raw[dropped, 195:258] == 0)
    assert np.allclose(right[~dropped], raw[~dropped, 195:258].reshape(-1, 21, 3))
    left = hands_sequence_to_landmarks(seq_dir / "forward_7.npy", "left")
    assert np.allclose(left, raw[:, 132:195].reshape(-1, 21, 3))
    assert np.isnan(hands_sequence_to_landmarks(seq_dir / "right_5.npy", "left")).all()
    auto = hands_sequence_to_landmarks(seq_dir / "right_5.npy", "auto")
    assert np.isnan(auto).all(axis=(1, 2)).sum() == 2  # the right hand, 28 of 30 frames


def test_holistic_errors(tmp_path: Path) -> None:
    with pytest.raises(DimeError, match=r"seq: expected a Holistic sequence of shape \(T, 258\), got \(3, 200\)"):
        holistic_to_landmarks(np.zeros((3, 200)), where="seq")
    with pytest.raises(DimeError, match="hand must be 'right', 'left' or 'auto', got 'both'"):
        holistic_to_landmarks(np.zeros((3, 258)), "both")  # type: ignore[arg-type]
    with pytest.raises(DimeError, match=r"gone\.npy: no such sequence file"):
        hands_sequence_to_landmarks(tmp_path / "gone.npy")


def test_save_rejects_other_suffixes(tmp_path: Path) -> None:
    with pytest.raises(DimeError, match=r"hand\.csv: landmark files end in \.npy or \.jsonl"):
        save_landmarks(tmp_path / "hand.csv", _landmarks(2))

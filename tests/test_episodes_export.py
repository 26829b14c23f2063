"""Exports for learners: numpy (.npz) and the LeRobotDataset v3 layout."""

from __future__ import annotations

import builtins
import json

import numpy as np
import pytest

from dime_cli.episodes.export import export_npz, load_npz
from dime_cli.episodes.lerobot import export_lerobot
from dime_cli.episodes.reader import open_episode
from dime_cli.errors import DimeError
from tests.episode_helpers import record_synthetic


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("exp")
    record_synthetic(d / "a.mcap", seconds=2.0).close({"status": "success", "success": True})
    record_synthetic(d / "b.mcap", seconds=1.2, task="flip").close({"status": "dropped"})
    return d


def test_npz_holds_every_kept_transition_in_order(folder, tmp_path):
    r = export_npz(folder, tmp_path / "x.npz")
    d = load_npz(r.out)
    trs = [open_episode(folder / f).transitions() for f in ("a.mcap", "b.mcap")]
    np.testing.assert_array_equal(d["states"], np.concatenate([t.states for t in trs]))
    np.testing.assert_array_equal(d["actions"], np.concatenate([t.actions for t in trs]))
    np.testing.assert_array_equal(d["episode"], np.r_[np.zeros(len(trs[0])), np.ones(len(trs[1]))])
    np.testing.assert_array_equal(d["times"], np.concatenate([t.times for t in trs]))
    assert r.samples == len(d["states"]) and r.episodes == 2 and r.skipped == []
    assert list(d["tasks"]) == ["rotate", "flip"] and json.loads(str(d["meta"]))["episodes"][1]["task"] == "flip"


def test_npz_task_filter_and_errors(folder, tmp_path):
    r = export_npz(folder, tmp_path / "f.npz", task="flip")
    assert r.episodes == 1 and "task 'rotate', not 'flip'" in r.skipped[0]
    with pytest.raises(DimeError, match=r"must be an \.npz file"):
        export_npz(folder, tmp_path / "x.csv")
    with pytest.raises(DimeError, match="no .mcap episodes found"):
        export_npz(tmp_path, tmp_path / "y.npz")
    (tmp_path / "junk.npz").write_bytes(b"nope")
    with pytest.raises(DimeError, match="not a dime transitions export"):
        load_npz(tmp_path / "junk.npz")


def test_lerobot_without_pyarrow_says_how_to_get_it(folder, tmp_path, monkeypatch):
    real_import = builtins.__import__

    def no_pyarrow(name, *args, **kwargs):
        if name.startswith("pyarrow"):
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_pyarrow)
    with pytest.raises(DimeError, match=r"needs pyarrow, which dime does not install: `pip install pyarrow`"):
        export_lerobot(folder, tmp_path / "ds")
    assert not (tmp_path / "ds").exists()


def test_lerobot_v3_layout(folder, tmp_path):
    pq = pytest.importorskip("pyarrow.parquet", reason="pyarrow is optional (pip install pyarrow)")
    import cv2

    out = tmp_path / "ds"
    r = export_lerobot(folder, out)
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 5.0 and info["total_episodes"] == 2
    assert info["total_frames"] == r.samples and info["total_tasks"] == 2
    data = pq.read_table(out / "data" / "chunk-000" / "file-000.parquet")
    assert data.num_rows == r.samples
    states = np.array(data.column("observation.state").to_pylist())
    npz = load_npz(export_npz(folder, tmp_path / "x.npz").out)
    np.testing.assert_allclose(states, npz["states"], rtol=1e-6)  # float32 of the same transitions
    episodes = pq.read_table(out / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pylist()
    assert [e["length"] for e in episodes] == [int((npz["episode"] == i).sum()) for i in range(2)]
    assert episodes[1]["dataset_from_index"] == episodes[0]["dataset_to_index"] == episodes[0]["length"]
    tasks = pq.read_table(out / "meta" / "tasks.parquet")
    assert tasks.column("task").to_pylist() == ["flip", "rotate"]
    assert json.loads(tasks.schema.metadata[b"pandas"])["index_columns"] == ["task"]
    video = out / "videos" / "observation.images.robot" / "chunk-000" / "file-000.mp4"
    cap = cv2.VideoCapture(str(video))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == r.samples
    cap.release()
    stats = json.loads((out / "meta" / "stats.json").read_text())
    assert np.allclose(stats["action"]["mean"], npz["actions"].mean(axis=0), atol=1e-6)
    with pytest.raises(DimeError, match="exists and is not empty"):
        export_lerobot(folder, out)

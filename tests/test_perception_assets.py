"""Hand-model resolution: --hand-model, $DIME_HAND_MODEL, the cache, and the download (file:// URLs only)."""

from __future__ import annotations

import urllib.error
import zipfile
from pathlib import Path

import pytest

from dime_cli.errors import DimeError
from dime_cli.perception import assets
from dime_cli.perception.assets import (
    DETECTOR_ENTRY,
    ENV_VAR,
    LANDMARK_ENTRY,
    cache_dir,
    load_hand_model,
    resolve_hand_model,
)


@pytest.fixture(autouse=True)
def isolated(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """No user cache or environment variable leaks into these tests."""
    monkeypatch.delenv(ENV_VAR, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))


def _bundle(path: Path, entries: tuple[str, ...] = (DETECTOR_ENTRY, LANDMARK_ENTRY)) -> Path:
    with zipfile.ZipFile(path, "w") as z:
        for name in entries:
            z.writestr(name, f"model bytes of {name}")
    return path


def test_explicit_path_wins(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    mine = _bundle(tmp_path / "mine.task")
    monkeypatch.setenv(ENV_VAR, str(_bundle(tmp_path / "env.task")))
    assert resolve_hand_model(mine) == mine
    assert resolve_hand_model(None) == tmp_path / "env.task"


def test_folder_with_two_models(tmp_path: Path) -> None:
    folder = tmp_path / "models"
    folder.mkdir()
    (folder / DETECTOR_ENTRY).write_bytes(b"d")
    with pytest.raises(DimeError, match=f"hand model folder {folder} \\(from --hand-model\\) lacks {LANDMARK_ENTRY}"):
        resolve_hand_model(folder)
    (folder / LANDMARK_ENTRY).write_bytes(b"l")
    assert resolve_hand_model(folder) == folder
    files = load_hand_model(folder)
    assert (files.detector, files.landmarks) == (b"d", b"l")


def test_bundle_bytes_match_its_entries(tmp_path: Path) -> None:
    files = load_hand_model(_bundle(tmp_path / "b.task"))
    assert files.detector == f"model bytes of {DETECTOR_ENTRY}".encode()
    assert files.landmarks == f"model bytes of {LANDMARK_ENTRY}".encode()


def test_bad_paths_name_their_origin(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(DimeError) as err:
        resolve_hand_model(tmp_path / "nope.task")
    assert str(err.value).startswith(f"hand model {tmp_path / 'nope.task'} (from --hand-model) does not exist: pass")
    assert "--hand-model PATH" in str(err.value) and ENV_VAR in str(err.value)
    (tmp_path / "text.task").write_text("not a zip")
    monkeypatch.setenv(ENV_VAR, str(tmp_path / "text.task"))
    with pytest.raises(DimeError, match=f"text.task \\(from {ENV_VAR}\\) is not a zip bundle"):
        resolve_hand_model(None)
    monkeypatch.setenv(ENV_VAR, str(_bundle(tmp_path / "half.task", (DETECTOR_ENTRY,))))
    with pytest.raises(DimeError, match=f"half.task \\(from {ENV_VAR}\\) lacks {LANDMARK_ENTRY}"):
        resolve_hand_model(None)


def test_cache_honours_xdg(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    assert cache_dir() == tmp_path / "xdg" / "dime"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache_dir() == tmp_path / "home" / ".cache" / "dime"


def test_cached_bundle_is_used_without_download(tmp_path: Path) -> None:
    cached = cache_dir() / "hand_landmarker.task"
    cached.parent.mkdir(parents=True)
    _bundle(cached)

    def no_network(*args: object, **kwargs: object) -> None:
        raise AssertionError("must not download when the cache has the bundle")

    assert resolve_hand_model(None, opener=no_network) == cached


def test_download_into_cache_from_a_file_url(tmp_path: Path) -> None:
    source = _bundle(tmp_path / "official.task")
    path = resolve_hand_model(None, url=source.as_uri())
    assert path == cache_dir() / "hand_landmarker.task"
    assert path.read_bytes() == source.read_bytes()
    assert sorted(p.name for p in path.parent.iterdir()) == ["hand_landmarker.task"]  # no temp file left


def test_bad_download_leaves_the_cache_empty(tmp_path: Path) -> None:
    junk = tmp_path / "junk.task"
    junk.write_text("<html>not found</html>")
    with pytest.raises(DimeError, match=r"the hand model downloaded from file://.*junk\.task is not a zip bundle"):
        resolve_hand_model(None, url=junk.as_uri())
    assert list(cache_dir().iterdir()) == []


def test_offline_is_a_one_line_error() -> None:
    def offline(url: str, timeout: float) -> None:
        raise urllib.error.URLError("no route to host")

    with pytest.raises(DimeError) as err:
        resolve_hand_model(None, opener=offline)
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith(f"no hand model found and downloading {assets.HAND_MODEL_URL} failed (no route to host)")
    assert message.endswith(f"or set {ENV_VAR}")
    assert list(cache_dir().iterdir()) == []
    with pytest.raises(DimeError, match=r"no hand model found \(nothing at .*hand_landmarker\.task\): pass"):
        resolve_hand_model(None, download=False)

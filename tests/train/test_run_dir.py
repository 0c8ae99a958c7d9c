"""A new run directory is removed again when the run fails before its first checkpoint, and only what
the run added goes from a folder that was there before."""

from __future__ import annotations

import pytest

from locomotion.train.run_dir import new_run_dir
from tests.train.conftest import unlink_failing


def test_a_run_that_fails_before_a_checkpoint_leaves_nothing(tmp_path):
    path = tmp_path / "runs" / "go1"
    with pytest.raises(RuntimeError, match="diverged"), new_run_dir(path):
        (path / "config.json").write_text("{}")
        (path / "events").mkdir()
        raise RuntimeError("diverged")
    assert not path.exists()


def test_of_a_folder_that_existed_only_what_the_run_added_goes(tmp_path):
    (tmp_path / "train.log").write_text("kept")
    with pytest.raises(KeyboardInterrupt), new_run_dir(tmp_path):
        (tmp_path / "config.json").write_text("{}")
        (tmp_path / "git").mkdir()
        raise KeyboardInterrupt
    assert [p.name for p in tmp_path.iterdir()] == ["train.log"]


def test_a_run_with_a_checkpoint_is_kept_whatever_ends_it(tmp_path):
    path = tmp_path / "run"
    with pytest.raises(RuntimeError), new_run_dir(path):
        (path / "config.json").write_text("{}")
        (path / "model_0.pt").write_bytes(b"weights")
        raise RuntimeError("a later failure")
    assert sorted(p.name for p in path.iterdir()) == ["config.json", "model_0.pt"]
    with new_run_dir(path):  # and a run that succeeds keeps everything
        pass
    assert path.is_dir()


@pytest.mark.parametrize("existed", [False, True], ids=["new folder", "folder that existed"])
def test_the_run_s_own_error_comes_through_a_cleanup_that_cannot_remove_everything(
    tmp_path, monkeypatch, existed
):
    """A file that cannot be removed, or one gone before its turn, never hides why the run failed."""
    path = tmp_path / "run"
    if existed:
        path.mkdir()
    unlink_failing(
        monkeypatch, {"locked": PermissionError("cannot remove locked"), "gone": FileNotFoundError("gone")}
    )
    with pytest.raises(RuntimeError, match="diverged"), new_run_dir(path):
        (path / "config.json").write_text("{}")
        (path / "events").mkdir()
        (path / "events" / "locked").write_text("")
        (path / "gone").write_text("")
        raise RuntimeError("diverged")
    assert not (path / "config.json").exists()  # what could go, went

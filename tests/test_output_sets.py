"""Result files are written as one set: all new or all as they were, whatever fails when."""

from __future__ import annotations

import dataclasses
import os

import pytest

from agvsmc import output
from agvsmc.output import check_targets, stage_files, write_files

NEW = {"a.csv": b"new a", "b.json": "new b", "c.png": b"new c"}


def _old_set(directory):
    directory.mkdir(exist_ok=True)
    for name in NEW:
        (directory / name).write_bytes(b"old " + name.encode())


def _contents(directory):
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir())}


def _old(directory):
    return {name: b"old " + name.encode() for name in NEW}


def test_a_new_set_lands_whole(tmp_path):
    out = tmp_path / "x" / "y"
    paths = write_files(out, NEW)
    assert [p.name for p in paths] == list(NEW)
    assert _contents(out) == {"a.csv": b"new a", "b.json": b"new b", "c.png": b"new c"}


def test_an_old_set_is_replaced_whole(tmp_path):
    _old_set(tmp_path)
    (tmp_path / "keep.txt").write_text("mine")
    write_files(tmp_path, NEW)
    got = _contents(tmp_path)
    assert got.pop("keep.txt") == b"mine"
    assert got == {"a.csv": b"new a", "b.json": b"new b", "c.png": b"new c"}


@pytest.mark.parametrize("fail_at", range(6))  # 3 backups + 3 moves into place
@pytest.mark.parametrize("error", [OSError("disk full"), KeyboardInterrupt()])
def test_a_failure_at_any_step_of_the_commit_leaves_the_old_set(
    tmp_path, monkeypatch, fail_at, error
):
    _old_set(tmp_path)
    real = os.replace
    calls = []

    def flaky(src, dst):
        calls.append((src, dst))
        if len(calls) == fail_at + 1:
            raise error
        return real(src, dst)

    staged = stage_files(tmp_path, NEW)
    monkeypatch.setattr(output.os, "replace", flaky)
    with pytest.raises(type(error)):
        staged.commit()
    monkeypatch.setattr(output.os, "replace", real)
    assert _contents(tmp_path) == _old(tmp_path)  # old, whole; no temporary or backup left


@pytest.mark.parametrize("fail_at", range(3))
@pytest.mark.parametrize("error", [OSError("disk full"), KeyboardInterrupt()])
def test_a_failure_while_staging_changes_nothing(tmp_path, monkeypatch, fail_at, error):
    _old_set(tmp_path)
    real = os.fdopen
    calls = []

    def flaky(fd, mode):
        calls.append(fd)
        if len(calls) == fail_at + 1:
            os.close(fd)
            raise error
        return real(fd, mode)

    monkeypatch.setattr(output.os, "fdopen", flaky)
    with pytest.raises(type(error)):
        write_files(tmp_path, NEW)
    assert _contents(tmp_path) == _old(tmp_path)


def test_a_failure_while_staging_removes_the_directories_it_made(tmp_path, monkeypatch):
    def broken(fd, mode):
        os.close(fd)
        raise OSError("no")

    monkeypatch.setattr(output.os, "fdopen", broken)
    with pytest.raises(OSError):
        write_files(tmp_path / "new" / "deeper", NEW)
    assert list(tmp_path.iterdir()) == []


def test_a_target_that_is_a_directory_is_refused_before_anything_moves(tmp_path):
    _old_set(tmp_path)
    (tmp_path / "c.png").unlink()
    (tmp_path / "c.png").mkdir()
    with pytest.raises(IsADirectoryError) as exc:
        write_files(tmp_path, NEW)
    assert str(exc.value) == f"{tmp_path / 'c.png'} exists and is not a regular file"
    got = _contents_files(tmp_path)
    assert got == {"a.csv": b"old a.csv", "b.json": b"old b.json"}
    with pytest.raises(IsADirectoryError):
        check_targets(tmp_path, ["c.png"])


def _contents_files(directory):
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir()) if p.is_file()}


def test_discard_leaves_no_trace(tmp_path):
    _old_set(tmp_path)
    staged = stage_files(tmp_path, NEW)
    assert len(list(tmp_path.iterdir())) == 6  # three old, three staged
    staged.discard()
    assert _contents(tmp_path) == _old(tmp_path)


def test_discard_removes_the_directories_staging_made(tmp_path):
    staged = stage_files(tmp_path / "new" / "deeper", NEW)
    staged.discard()
    assert list(tmp_path.iterdir()) == []


def test_a_failed_commit_removes_the_directories_staging_made(tmp_path, monkeypatch):
    real = os.replace
    calls = []

    def flaky(src, dst):
        calls.append(src)
        if len(calls) == 2:
            raise OSError("disk full")
        return real(src, dst)

    staged = stage_files(tmp_path / "new", NEW)
    monkeypatch.setattr(output.os, "replace", flaky)
    with pytest.raises(OSError):
        staged.commit()
    assert list(tmp_path.iterdir()) == []


def test_reproduce_checks_every_target_before_any_experiment_runs(tmp_path, monkeypatch):
    from agvsmc.report import output_names, reproduce
    from agvsmc.studies import EXPERIMENTS

    assert output_names(["fig4", "robustness"]) == [
        "fig4_reaching.png",
        "robustness.png",
        "metrics.json",
        "report.md",
    ]
    ran = []
    monkeypatch.setitem(
        EXPERIMENTS,
        "fig4",
        dataclasses.replace(EXPERIMENTS["fig4"], run=lambda **kw: ran.append(kw)),
    )
    for name in ("fig4_reaching.png", "report.md"):
        (tmp_path / name).mkdir()
        with pytest.raises(IsADirectoryError) as exc:
            reproduce(tmp_path, only=["fig4"])
        assert str(exc.value) == f"{tmp_path / name} exists and is not a regular file"
        (tmp_path / name).rmdir()
    assert ran == []

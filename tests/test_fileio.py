"""Atomic writes: a file appears whole or not at all, and failures name what was written."""

from __future__ import annotations

import pytest

from gdgaco_mav.errors import MissionFileError, UsageError
from gdgaco_mav.fileio import atomic_write, atomic_write_text


def test_atomic_write_text__replaces_the_target_whole(tmp_path):
    target = tmp_path / "m.txt"
    target.write_text("old\n")
    atomic_write_text(target, "new\n", error=MissionFileError)
    assert target.read_text() == "new\n"
    assert [p.name for p in tmp_path.iterdir()] == ["m.txt"]  # no temporary left behind


def test_atomic_write__a_failing_writer_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "m.txt"
    target.write_text("old\n")

    def half_then_fail(tmp: str) -> None:
        with open(tmp, "w") as fh:
            fh.write("half")
        raise RuntimeError("writer broke")

    with pytest.raises(RuntimeError, match="writer broke"):
        atomic_write(target, half_then_fail, error=MissionFileError)
    assert target.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["m.txt"]


def test_atomic_write__missing_directory_is_one_typed_line(tmp_path):
    with pytest.raises(UsageError) as info:
        atomic_write_text(tmp_path / "nope" / "r.json", "{}", error=UsageError, what="--report")
    msg = str(info.value)
    assert msg.startswith("--report ") and "does not exist" in msg and "\n" not in msg


def test_atomic_write__a_directory_target_is_refused(tmp_path):
    with pytest.raises(MissionFileError, match="is a directory"):
        atomic_write_text(tmp_path, "x", error=MissionFileError)


def test_read_text__missing_directory_and_binary_files_are_one_typed_line(tmp_path):
    from gdgaco_mav.errors import ConfigError
    from gdgaco_mav.fileio import read_text

    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe\x00 not utf-8")
    (tmp_path / "ok.toml").write_text("a = 1\n")
    assert read_text(tmp_path / "ok.toml", error=ConfigError) == "a = 1\n"
    for name, fragment in (("none.toml", "no such file"), ("", "is a directory"),
                           ("bin.toml", "not a text file")):
        with pytest.raises(ConfigError) as info:
            read_text(tmp_path / name, error=ConfigError)
        assert fragment in str(info.value) and "\n" not in str(info.value)

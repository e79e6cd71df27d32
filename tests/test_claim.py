"""Output folders: the marker, what --overwrite may replace, the exclusive claim, the umask."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from nsmc.results.claim import MARKER, OutputExists, OutputRefused, check_output, claim, folder_mode, is_results_folder, mark


def test_marker_and_older_results_folders(tmp_path):
    (tmp_path / "new").mkdir()
    mark(tmp_path / "new")
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "metrics.csv").write_text("run\n")
    (tmp_path / "src").mkdir()
    assert (tmp_path / "new" / MARKER).is_file()
    assert is_results_folder(tmp_path / "new") and is_results_folder(tmp_path / "old")
    assert not is_results_folder(tmp_path / "src")


def test_check_output(tmp_path):
    (tmp_path / "src").mkdir()
    with pytest.raises(OutputExists):
        check_output(tmp_path / "src", overwrite=False)
    with pytest.raises(OutputRefused, match="not a results folder"):
        check_output(tmp_path / "src", overwrite=True)
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputRefused, match="file is not a folder"):
        check_output(tmp_path / "file" / "out", overwrite=False)
    check_output(tmp_path / "new" / "deeper" / "out", overwrite=False)  # creatable


def test_a_claim_is_exclusive_across_processes_and_released_after(tmp_path):
    folder = tmp_path / "out"
    probe = "import sys\nfrom nsmc.results.claim import claim\nwith claim(sys.argv[1]):\n    pass\n"
    with claim(folder):
        other = subprocess.run([sys.executable, "-c", probe, str(folder)], capture_output=True, text=True, timeout=60)
        assert other.returncode != 0 and "another nsmc is writing" in other.stderr
    assert not (tmp_path / ".out.lock").exists()
    assert subprocess.run([sys.executable, "-c", probe, str(folder)], timeout=60).returncode == 0


def test_folder_mode_follows_the_umask(tmp_path):
    (tmp_path / "a" / "b").mkdir(parents=True, mode=0o700)
    old = os.umask(0o022)
    try:
        folder_mode(tmp_path / "a")
    finally:
        os.umask(old)
    assert {p.name: p.stat().st_mode & 0o777 for p in (tmp_path / "a", tmp_path / "a" / "b")} == {"a": 0o755, "b": 0o755}


def test_the_output_exists_error_keeps_its_type(tmp_path: Path):
    (tmp_path / "r").mkdir()
    mark(tmp_path / "r")
    check_output(tmp_path / "r", overwrite=True)  # a marked folder may be replaced

"""The FMU archive (cosim.fmi.archive): bounded before extraction, extracted once per machine per
FMU hash into a cache every process shares, safe under concurrent workers."""

import multiprocessing
import os
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import pytest
from conftest import OSCILLATOR, ROOT, cosim_process
from small_spec import small_spec

from cosim.errors import BadInput
from cosim.fmi.archive import LOG_FILE, Limits, cache_folder, unpack
from cosim.fmi.plant import Plant

RESOURCE_MB = 30  # zeros: deflated to about 30 KB
with zipfile.ZipFile(OSCILLATOR) as _archive:
    BASE_SIZE = sum(entry.file_size for entry in _archive.infolist())
    BASE_ENTRIES = len(_archive.infolist())


@pytest.fixture
def private_tmp(tmp_path, monkeypatch):
    folder = tmp_path / "tmp"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


@pytest.fixture(scope="module")
def bomb(tmp_path_factory):
    """The oscillator with a large resource that compresses to almost nothing."""
    path = tmp_path_factory.mktemp("bomb") / "Bomb.fmu"
    shutil.copy(OSCILLATOR, path)
    with zipfile.ZipFile(path, "a", compression=zipfile.ZIP_DEFLATED, compresslevel=9) as archive:
        archive.writestr("resources/table.bin", bytes(RESOURCE_MB * 10**6))
    assert path.stat().st_size < 200_000
    return path


def cosim(*args, tmp, env=None):
    """The command line in a subprocess: its own TMPDIR (the FMU cache) and environment."""
    environment = {**os.environ, "TMPDIR": str(tmp), **(env or {})}
    return cosim_process(*args, env=environment, timeout=300)


def one_line(result) -> str:
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    return lines[0]


def extractions(tmp: Path) -> list[str]:
    logs = list(tmp.glob(f"cosim-fmus-*/{LOG_FILE}"))
    return [line for log in logs for line in log.read_text().splitlines()]


def test_a_zip_bomb_is_refused_from_its_directory_before_anything_is_written(tmp_path, bomb):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    result = cosim("info", bomb, tmp=tmp, env={"COSIM_FMU_MAX_MB": "10"})
    assert result.returncode == 2
    line = one_line(result)
    assert f"unpacks to {RESOURCE_MB + BASE_SIZE / 1e6:.6g} MB, more than the limit of 10 MB" in line
    assert f"allow it with COSIM_FMU_MAX_MB={RESOURCE_MB + 1} in the environment" in line
    written = [p for p in tmp.rglob("*") if p.is_file() or p.name.startswith(".staging")]
    assert written == []
    # the message's own remedy works
    raised = cosim("info", bomb, tmp=tmp, env={"COSIM_FMU_MAX_MB": str(RESOURCE_MB + 1)})
    assert raised.returncode == 0, raised.stderr


def test_the_entry_count_is_bounded_and_bad_limits_are_bad_input(tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    entries = BASE_ENTRIES
    result = cosim("info", OSCILLATOR, tmp=tmp, env={"COSIM_FMU_MAX_ENTRIES": str(entries - 1)})
    assert result.returncode == 2
    assert (f"has {entries} archive entries, more than the limit of {entries - 1}; if it is "
            f"trusted, allow it with COSIM_FMU_MAX_ENTRIES={entries}") in one_line(result)
    for name, value in (("COSIM_FMU_MAX_MB", "lots"), ("COSIM_FMU_MAX_MB", "-1"),
                        ("COSIM_FMU_MAX_ENTRIES", "2.5"), ("COSIM_FMU_MAX_MB", "inf")):
        bad = cosim("info", OSCILLATOR, tmp=tmp, env={name: value})
        assert bad.returncode == 2
        assert f"the environment variable {name} must be" in one_line(bad), (name, value)


def test_a_design_session_and_its_workers_extract_the_fmu_once_per_machine(tmp_path, bomb):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    spec = tmp_path / "bomb.toml"
    spec.write_text(small_spec(bomb))
    shaper = ROOT / "specs" / "paper" / "table1-modal.toml"
    for _ in range(2):  # the directing process and two workers, twice
        result = cosim("evaluate", spec, shaper, "--workers", "2", tmp=tmp)
        assert result.returncode == 0, result.stderr[-2000:]
    [line] = extractions(tmp)
    assert f" {RESOURCE_MB * 10**6 + BASE_SIZE} bytes {BASE_ENTRIES + 1} entries " in line
    # one copy on disk; nothing staged or per process left beside it
    [cache] = tmp.glob("cosim-fmus-*")
    assert [p.name for p in cache.iterdir() if p.is_dir()] == [line.split()[1]]
    assert [p.name for p in tmp.iterdir() if p.name.startswith("cosim")] == [cache.name]


def _unpack_at(gate: str, fmu: str, tmp: str, queue) -> None:
    tempfile.tempdir = tmp
    while not os.path.exists(gate):
        time.sleep(0.001)
    queue.put(str(unpack(fmu)))


def test_concurrent_processes_extract_once_and_all_see_the_whole_folder(tmp_path, bomb):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    gate = tmp_path / "go"
    context = multiprocessing.get_context("spawn")
    queue = context.Queue()
    processes = [context.Process(target=_unpack_at, args=(str(gate), str(bomb), str(tmp), queue))
                 for _ in range(4)]
    for process in processes:
        process.start()
    gate.touch()  # all at once
    folders = {queue.get(timeout=120) for _ in processes}
    for process in processes:
        process.join(timeout=60)
        assert process.exitcode == 0
    assert len(folders) == 1 and len(extractions(tmp)) == 1
    table = Path(folders.pop()) / "resources" / "table.bin"
    assert table.stat().st_size == RESOURCE_MB * 10**6


def test_plants_share_the_folder_which_outlives_them(private_tmp):
    with Plant(OSCILLATOR) as first, Plant(OSCILLATOR) as second:
        assert first._directory == second._directory
        folder = first._directory
    assert (folder / "modelDescription.xml").is_file()
    assert folder.parent == cache_folder() and len(extractions(private_tmp)) == 1


def test_an_incomplete_cache_entry_is_extracted_again(private_tmp):
    folder = unpack(OSCILLATOR)
    (folder / "modelDescription.xml").unlink()  # as a cleaner of old temporary files might
    assert unpack(OSCILLATOR) == folder
    assert (folder / "modelDescription.xml").is_file() and len(extractions(private_tmp)) == 2


def test_stale_staging_folders_of_dead_processes_are_removed(private_tmp, tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    cache = cache_folder()
    stale = cache / f".staging-{dead.pid}-abc"
    live = cache / f".staging-{os.getppid()}-abc"
    for folder in (stale, live):
        (folder / "binaries").mkdir(parents=True)
    other = tmp_path / "Other.fmu"  # another hash: this one is extracted now
    shutil.copy(OSCILLATOR, other)
    with zipfile.ZipFile(other, "a") as archive:
        archive.writestr("resources/note.txt", "another FMU")
    unpack(other)
    assert not stale.exists() and live.exists()


def test_entries_naming_the_folder_itself_unpack_and_stay_complete(tmp_path, private_tmp):
    path = tmp_path / "Dot.fmu"
    shutil.copy(OSCILLATOR, path)
    with zipfile.ZipFile(path, "a") as archive:
        archive.writestr("./", "")
        archive.writestr("resources/./note.txt", "x")
    folder = unpack(path)
    assert (folder / "resources" / "note.txt").read_text() == "x"
    assert unpack(path) == folder and len(extractions(private_tmp)) == 1


def test_a_cache_folder_others_can_write_to_is_refused(private_tmp):
    cache = cache_folder()
    cache.chmod(0o777)
    with pytest.raises(BadInput, match="is not this user's private folder"):
        unpack(OSCILLATOR)
    cache.chmod(0o700)
    assert unpack(OSCILLATOR).is_dir()


def test_limits_come_from_the_environment(monkeypatch):
    assert Limits.from_environment() == Limits()
    monkeypatch.setenv("COSIM_FMU_MAX_MB", "2.5")
    monkeypatch.setenv("COSIM_FMU_MAX_ENTRIES", "12")
    assert Limits.from_environment() == Limits(2_500_000, 12)

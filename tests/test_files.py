"""cosim.common.toml.read_toml, the one reader of spec, shaper and table files: the text and the
document of a good file, and each refusal in the exact words the user sees; and the rest of
cosim.common.files: the output folder's lock, a full disk, the temporary folder."""

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from cosim.common.files import (
    LOCK_FILE,
    TEXT_LIMIT,
    FolderLock,
    read_json,
    temporary_folder,
    write_atomically,
)
from cosim.common.toml import read_toml
from cosim.errors import BadInput, SimulationFailed

REPO = Path(__file__).resolve().parents[1]


def refusal(path, what="spec") -> str:
    with pytest.raises(BadInput) as caught:
        read_toml(path, what)
    return str(caught.value)


def test_a_good_file_gives_its_text_and_its_document(tmp_path):
    path = tmp_path / "spec.toml"
    path.write_text('[plant]\nfmu = "a.fmu"\n\n[filter]\nimpulses = 3\n')
    text, document = read_toml(path, "spec")
    assert text == path.read_text()
    assert document == {"plant": {"fmu": "a.fmu"}, "filter": {"impulses": 3}}


def test_the_path_may_be_a_string(tmp_path):
    path = tmp_path / "shaper.toml"
    path.write_text("[shaper]\ntimes = [0.0]\n")
    assert read_toml(str(path), "shaper")[1] == {"shaper": {"times": [0.0]}}


def test_text_that_is_not_toml_names_the_file_line_and_column(tmp_path):
    path = tmp_path / "spec.toml"
    path.write_text('[plant]\nfmu = "a"\n[[x]\n')
    assert refusal(path) == (f"{path}: not valid TOML: Expected ']]' at the end of an array "
                             "declaration (at line 3, column 4)")
    path.write_text("a = 1\na = 2\n")
    assert refusal(path, "table") == (f"{path}: not valid TOML: Cannot overwrite a value "
                                      "(at line 2, column 6)")


def test_a_missing_file(tmp_path):
    assert refusal(tmp_path / "none.toml", "shaper") == f"{tmp_path}/none.toml: shaper file not found"


def test_a_folder(tmp_path):
    assert refusal(tmp_path, "table") == f"{tmp_path}: is a folder, not a table file"


def test_a_fifo_is_refused_without_waiting_for_a_writer(tmp_path):
    fifo = tmp_path / "spec.toml"
    os.mkfifo(fifo)
    assert refusal(fifo) == (f"{fifo}: is not a regular file (a device, FIFO or socket), so it "
                             "cannot be a spec file")


def test_a_device():
    assert refusal("/dev/zero", "shaper") == ("/dev/zero: is not a regular file (a device, FIFO "
                                              "or socket), so it cannot be a shaper file")


def test_a_file_too_large(tmp_path):
    path = tmp_path / "spec.toml"
    path.write_bytes(b"#" * (TEXT_LIMIT + 1))
    assert refusal(path) == f"{path}: larger than 16 MiB, too large for a spec file"


def test_text_that_is_not_utf8(tmp_path):
    path = tmp_path / "spec.toml"
    path.write_bytes(b'a = "caf\xe9"\n')
    assert refusal(path) == f"{path}: the spec file is not UTF-8 text (byte 8)"


def test_a_path_that_is_not_utf8_is_shown_with_escapes(tmp_path):
    path = tmp_path / os.fsdecode(b"caf\xe9.toml")
    assert refusal(path) == f"{tmp_path}/caf\\xe9.toml: spec file not found"
    path.write_text("x = 1\n")
    assert read_toml(path, "spec") == ("x = 1\n", {"x": 1})


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads any file")
def test_a_file_without_read_permission(tmp_path):
    path = tmp_path / "spec.toml"
    path.write_text("x = 1\n")
    path.chmod(0)
    assert refusal(path) == f"{path}: cannot read the spec file (permission denied)"


# -- nesting, link loops ------------------------------------------------------------------------

@pytest.mark.parametrize("nested", ["a = " + "[" * 3000 + "]" * 3000,
                                    "a = " + "{b = " * 3000 + "}" * 3000])
def test_toml_nested_thousands_deep_is_refused_in_one_line(tmp_path, nested):
    path = tmp_path / "deep.toml"
    path.write_text(nested + "\n")
    assert refusal(path, "shaper") == (f"{path}: its arrays or tables are nested too deeply to "
                                       "read as a shaper file")


def test_json_nested_100k_deep_is_refused_in_one_line(tmp_path):
    path = tmp_path / "results.json"
    path.write_text("[" * 100_000)
    with pytest.raises(BadInput) as caught:
        read_json(path, "results")
    assert str(caught.value) == (f"{path}: not a results file cosim wrote (its arrays or "
                                 "objects are nested too deeply to read)")


def test_a_loop_of_symbolic_links_is_refused(tmp_path):
    (tmp_path / "a.toml").symlink_to(tmp_path / "b.toml")
    (tmp_path / "b.toml").symlink_to(tmp_path / "a.toml")
    assert refusal(tmp_path / "a.toml") == (f"{tmp_path}/a.toml: is a loop of symbolic links, "
                                            "not a spec file; point the link at the file itself")


# -- the output folder's lock ------------------------------------------------------------------

def test_a_locked_folder_is_refused_naming_the_holder_and_freed_after(tmp_path):
    out = tmp_path / "out"
    with FolderLock(out, "--out out") as held:
        assert (out / LOCK_FILE).read_text() == f"{os.getpid()}\n"
        with pytest.raises(BadInput) as caught:
            FolderLock(out, "--out out").__enter__()
        assert str(caught.value) == (f"--out out: another cosim command (pid {os.getpid()}) is "
                                     "writing into this folder; wait for it to end, or choose "
                                     "another folder")
        assert held.stream is not None
    assert not out.exists()  # made for the lock, nothing written: removed again
    with FolderLock(out, "--out out"):  # free again
        (out / "results.json").write_text("{}")
    assert sorted(p.name for p in out.iterdir()) == ["results.json"]


def test_a_lock_of_a_killed_process_is_taken_over(tmp_path):
    """SIGKILL leaves the lock file behind; the kernel has dropped the flock with the process,
    so the next command takes the folder (the file's stale pid only informs)."""
    out = tmp_path / "out"
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time\nfrom cosim.common.files import FolderLock\n"
         f"lock = FolderLock({str(out)!r}, 'x')\nlock.__enter__()\nprint('held', flush=True)\n"
         "time.sleep(60)"],
        stdout=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": str(REPO)})
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(BadInput, match=f"pid {holder.pid}"):
            FolderLock(out, "--out out").__enter__()
    finally:
        holder.kill()
        holder.wait()
    assert (out / LOCK_FILE).read_text() == f"{holder.pid}\n"  # stale, left by SIGKILL
    with FolderLock(out, "--out out"):
        assert (out / LOCK_FILE).read_text() == f"{os.getpid()}\n"
    assert list(out.iterdir()) == []  # the lock file gone; the folder was not made by this lock


def test_the_lock_makes_missing_parents_and_refuses_a_file_on_the_way(tmp_path):
    with FolderLock(tmp_path / "a" / "b" / "c", "--out a/b/c"):
        assert (tmp_path / "a" / "b" / "c").is_dir()
        (tmp_path / "a" / "b" / "c" / "kept").write_text("x")
    assert (tmp_path / "a" / "b" / "c" / "kept").exists()
    (tmp_path / "file").write_text("x")
    with pytest.raises(BadInput, match="file exists and is not a folder"):
        FolderLock(tmp_path / "file" / "c", "--out file/c").__enter__()


# -- a full disk -------------------------------------------------------------------------------

def test_a_full_disk_is_named_and_the_old_file_kept(tiny_disk):
    path = tiny_disk / "results.json"
    write_atomically(path, "old\n")
    with pytest.raises(SimulationFailed) as caught:
        write_atomically(path, "x" * 200_000)
    assert str(caught.value) == (f"cannot write {path}: the disk is full (No space left on "
                                 "device); free some space, or choose another folder")
    assert path.read_text() == "old\n"
    assert [p.name for p in tiny_disk.iterdir()] == ["results.json"]  # no temporary left


# -- the temporary folder ----------------------------------------------------------------------

def test_no_usable_temporary_folder_says_to_set_tmpdir(monkeypatch, tmp_path):
    def none():
        raise FileNotFoundError("No usable temporary directory found")

    monkeypatch.setattr(tempfile, "gettempdir", none)
    with pytest.raises(BadInput, match=r"no usable temporary folder .*; set TMPDIR to a "
                                       r"writable folder$"):
        temporary_folder()


def test_the_working_folder_is_never_the_temporary_folder(monkeypatch, tmp_path):
    """What tempfile falls back to when /tmp and /var/tmp cannot be written."""
    for name in ("TMPDIR", "TEMP", "TMP"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    with pytest.raises(BadInput, match=f"does not use the working folder {tmp_path} instead"):
        temporary_folder()
    monkeypatch.setenv("TMPDIR", str(tmp_path))  # unless the user chose it
    assert temporary_folder() == tmp_path

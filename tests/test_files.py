"""cosim.common.toml.read_toml, the one reader of spec, shaper and table files: the text and the
document of a good file, and each refusal in the exact words the user sees."""

import os

import pytest

from cosim.common.files import TEXT_LIMIT
from cosim.common.toml import read_toml
from cosim.errors import BadInput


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

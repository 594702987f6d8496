"""The documentation: the MkDocs site in docs/ builds in strict mode without a warning, every
relative link in docs/ and README.md reaches a file, and the README's worked spec loads."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from cosim.spec.reader import load_spec

ROOT = Path(__file__).resolve().parents[1]
PAGES = sorted((ROOT / "docs").glob("*.md"))
# [text](target) and [text]: target, skipping images' and code spans' look-alikes
LINK = re.compile(r"\]\(([^)\s]+)\)|^\[[^\]]+\]:\s*(\S+)", re.M)


def relative_links(path: Path) -> list[str]:
    text = re.sub(r"```.*?```", "", path.read_text(encoding="utf-8"), flags=re.S)
    text = re.sub(r"`[^`\n]*`", "", text)
    found = [a or b for a, b in LINK.findall(text)]
    return [link for link in found if not re.match(r"[a-z][a-z0-9+.-]*:|#", link)]


def test_the_site_builds_strict_without_a_warning(tmp_path):
    pytest.importorskip("mkdocstrings")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
           "NO_MKDOCS_2_WARNING": "1"}
    result = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file",
                             str(ROOT / "mkdocs.yml"), "--site-dir", str(tmp_path / "site")],
                            capture_output=True, text=True, env=env, timeout=300)
    output = result.stdout + result.stderr
    assert result.returncode == 0, output[-3000:]
    assert "WARNING" not in output, output[-3000:]
    assert (tmp_path / "site" / "reference" / "index.html").is_file()
    reference = (tmp_path / "site" / "reference" / "index.html").read_text(encoding="utf-8")
    for name in ("cosim.api.design", "cosim.api.evaluate", "cosim.shapers.filter.Shaper",
                 "cosim.fmi.plant.Plant", "cosim.errors.BadInput"):
        assert f'id="{name}"' in reference, name


def test_every_page_is_in_the_nav():
    config = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    listed = set(re.findall(r"^\s+- [^:]+: (\S+\.md)$", config, re.M))
    assert listed == {page.name for page in PAGES}


@pytest.mark.parametrize("path", [ROOT / "README.md", *PAGES], ids=lambda p: p.name)
def test_relative_links_reach_a_file(path):
    links = relative_links(path)
    missing = [link for link in links if not (path.parent / link.split("#")[0]).exists()]
    assert missing == [], missing


def test_the_readmes_worked_spec_loads(tmp_path):
    """Saved in the repository's folder as the README says, it is a valid spec."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    block = readme.split("## A worked example", 1)[1].split("```toml", 1)[1].split("```", 1)[0]
    spec_file = tmp_path / "mine.toml"  # its fmu path is relative to the repository's folder
    spec_file.write_text(block.replace('"fmus/', f'"{ROOT.as_posix()}/fmus/'), encoding="utf-8")
    spec = load_spec(spec_file)
    assert spec.final_time == 12.0 and spec.methods == ("modal", "direct")

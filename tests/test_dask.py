"""Designs and evaluations on a real Dask distributed cluster (``dask scheduler`` and ``dask
worker`` processes on loopback) give exactly what local worker processes give."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from cluster import dask_cluster
from small_spec import small_spec

distributed = pytest.importorskip("distributed")

ROOT = Path(__file__).resolve().parents[1]
SPECS = ROOT / "specs"



@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    with dask_cluster(tmp_path_factory.mktemp("dask")) as address:
        yield address


def cosim(*args):
    return subprocess.run([sys.executable, "-m", "cosim.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=600)


def test_design_on_dask_equals_local(tmp_path, cluster):
    spec = tmp_path / "small.toml"
    spec.write_text(small_spec(ROOT / "fmus" / "ThreeMassOscillator.fmu"))
    local = cosim("design", spec, "--out", tmp_path / "local")
    assert local.returncode == 0, local.stderr[-2000:]
    remote = cosim("design", spec, "--out", tmp_path / "dask", "--scheduler", cluster)
    assert remote.returncode == 0, remote.stderr[-2000:]
    for method in ("modal", "direct"):
        assert ((tmp_path / "local" / f"shaper-{method}.toml").read_text()
                == (tmp_path / "dask" / f"shaper-{method}.toml").read_text())
    local_results = json.loads((tmp_path / "local" / "results.json").read_text())
    remote_results = json.loads((tmp_path / "dask" / "results.json").read_text())
    assert local_results["shapers"] == remote_results["shapers"]


def test_evaluate_on_dask_equals_local(cluster):
    shapers = [SPECS / "paper" / f"table3-{m}.toml" for m in ("energy", "modal")]
    local = cosim("evaluate", SPECS / "crane.toml", *shapers, "--costs", "--json")
    remote = cosim("evaluate", SPECS / "crane.toml", *shapers, "--costs", "--json",
                   "--scheduler", cluster)
    assert local.returncode == 0 and remote.returncode == 0, remote.stderr
    assert json.loads(local.stdout) == json.loads(remote.stdout)


def test_an_unreachable_scheduler_is_bad_input(tmp_path):
    result = cosim("evaluate", SPECS / "oscillator.toml", SPECS / "paper" / "table1-modal.toml",
                   "--scheduler", "tcp://127.0.0.1:1")
    assert result.returncode == 2
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:1" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1

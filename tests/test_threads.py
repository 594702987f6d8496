"""Shapers that do not depend on BLAS threading: every process that computes runs its numerical
libraries on one thread (cosim.runtime.threads), so a design under OPENBLAS_NUM_THREADS=1 and one under
the machine's default give the same files, byte for byte."""

import os
import subprocess
import sys

import pytest
from conftest import OSCILLATOR, SPECS, cosim_process
from small_spec import small_spec
from threadpoolctl import threadpool_info

from cosim.runtime.executors import WorkerPool
from cosim.spec.reader import load_spec
from cosim.study.session import Session

THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def blas_threads() -> list[int]:
    return sorted({pool["num_threads"] for pool in threadpool_info()})


def design(spec, out, threads: int | None):
    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARIABLES}
    if threads is not None:
        env["OPENBLAS_NUM_THREADS"] = str(threads)
    # a process of its own: BLAS reads its thread variables when it loads
    result = cosim_process("design", spec, "--out", out, env=env)
    assert result.returncode == 0, result.stderr[-2000:]


# two whole designs in processes of their own, byte for byte: minutes
@pytest.mark.slow
def test_the_design_is_the_same_under_one_blas_thread_and_the_default(tmp_path):
    # two starts a method of eight iterations: every iteration runs the same linear algebra
    # (the costs over the samples, the optimizer's steps), so a difference BLAS threading made
    # would show in the first ones; more would only take longer
    spec = tmp_path / "small.toml"
    spec.write_text(small_spec(OSCILLATOR, starts=2, iterations=8))
    design(spec, tmp_path / "one", threads=1)
    # the default, or two threads on a machine whose default is one (the difference must show)
    design(spec, tmp_path / "default", threads=None if (os.cpu_count() or 1) > 1 else 2)
    for method in ("modal", "direct"):
        one = (tmp_path / "one" / f"shaper-{method}.toml").read_bytes()
        default = (tmp_path / "default" / f"shaper-{method}.toml").read_bytes()
        assert one == default, method


def test_local_workers_and_the_directing_session_run_blas_on_one_thread(tmp_path):
    with WorkerPool(2) as pool:
        assert pool.run_tasks([(blas_threads, ())] * 2) == [[1], [1]]
    spec = tmp_path / "small.toml"
    spec.write_text(small_spec(OSCILLATOR))
    before = blas_threads()
    with Session(load_spec(spec), workers=1, need_modes=False):
        assert blas_threads() == [1]
    assert blas_threads() == before  # a user's own session gets its threads back


def test_evaluate_pins_blas_once_its_session_starts(tmp_path):
    """`cosim evaluate` loads and pins BLAS only as its session starts (after its workers,
    cosim.runtime.threads.pin_when_computing): the process still ends on one thread, as a
    command pinned at its start would."""
    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARIABLES}
    env["OPENBLAS_NUM_THREADS"] = "2"  # a default of two, that the pin must bring to one
    code = ("import sys\nfrom cosim.cli import main\ntry:\n    main(sys.argv[1:])\n"
            "except SystemExit:\n    pass\nfrom threadpoolctl import threadpool_info\n"
            "print(sorted({p['num_threads'] for p in threadpool_info()}))")
    result = subprocess.run([sys.executable, "-c", code, "evaluate", str(SPECS / "oscillator.toml"),
                             str(SPECS / "paper/table1-modal.toml"), "--samples", "2",
                             "--workers", "1", "--no-residual"],
                            capture_output=True, text=True, env=env, timeout=300)
    assert result.stdout.strip().splitlines()[-1] == "[1]", result.stdout + result.stderr

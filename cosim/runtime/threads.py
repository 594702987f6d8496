"""Numerical libraries held to one thread, so that a design's numbers do not depend on how many
threads BLAS and LAPACK happen to use.

OpenBLAS splits some kernels over its threads whatever the size of the problem: its packed
triangular matrix-vector product (dtpmv), which scipy's SLSQP applies to the factors of its
BFGS matrix at every iteration, sums in another order under two threads than under one. The
iterates then differ in the last bits, SLSQP takes other steps, and the shapers differ: by up
to 2e-10 s in a switching time on tests/small_spec.py, by 7.5e-7 in amplitude on an oscillator
design on a Dask cluster (whose workers run one BLAS thread). Every process that computes (the
local pool's workers, Dask's workers, the directing process) therefore runs its numerical
libraries on one thread; the work is parallel over processes instead.
"""

from __future__ import annotations

__all__ = ["one_thread", "pin_to_one_thread", "pin_when_computing"]

_pinned = None  # this process's threadpoolctl limiter, once set
_deferred = False  # pin_when_computing asked for: the next one_thread() pins for good


def _load_numerical_libraries() -> None:
    """Load numpy's and scipy's BLAS and LAPACK: threadpoolctl limits only the libraries
    already loaded (scipy.linalg loads the one scipy.optimize's SLSQP calls)."""
    import numpy.linalg  # noqa: F401
    import scipy.linalg  # noqa: F401


def pin_to_one_thread() -> None:
    """Hold this process's numerical libraries to one thread from now on (a worker's setup;
    idempotent)."""
    global _pinned
    if _pinned is None:
        from threadpoolctl import threadpool_limits

        _load_numerical_libraries()
        _pinned = threadpool_limits(limits=1)


def pin_when_computing() -> None:
    """Hold this process's numerical libraries to one thread for good from its first
    ``one_thread()`` on: for a command whose computing starts in a session (cosim design,
    cosim evaluate), which starts its workers before it loads BLAS and LAPACK here, so that the
    two starts overlap. Nothing before the session computes."""
    global _deferred
    _deferred = True


def one_thread():
    """A context in which this process's numerical libraries run on one thread, restored
    after (the directing process's side, which may be a user's own session); after
    ``pin_when_computing`` the first one pins them for good."""
    global _deferred
    from threadpoolctl import threadpool_limits

    if _deferred:
        _deferred = False
        pin_to_one_thread()

    _load_numerical_libraries()
    return threadpool_limits(limits=1)

"""Samples of the uncertain parameters (Eq. 15's box), and their probability weights (Eq. 18's
remark): a grid, a Latin hypercube or a Sobol sequence from scipy.stats.qmc."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from cosim.common.files import shown
from cosim.errors import BadInput
from cosim.spec import workload
from cosim.spec.model import Spec, UncertainParameter
from cosim.spec.workload import validation_count


@dataclass(frozen=True)
class Samples:
    """Points of the uncertain box: ``values[j, i]`` is parameter ``names[i]`` at sample ``j``;
    ``weights[j]`` multiplies sample j's cost in the minimax (1 for a uniform distribution)."""

    names: tuple[str, ...]
    values: np.ndarray
    weights: np.ndarray

    def __len__(self) -> int:
        return len(self.values)

    def parameters(self, j: int) -> dict[str, float]:
        return {name: float(v) for name, v in zip(self.names, self.values[j])}

    def __iter__(self):
        return (self.parameters(j) for j in range(len(self)))


def make_samples(parameters: tuple[UncertainParameter, ...], sampling: str, count: int,
                 seed: int = 0) -> Samples:
    """``count`` points per parameter on a grid (so count**d in all), or ``count`` points of a
    Latin hypercube or a scrambled Sobol sequence, scaled to the box. Seeded: the same spec gives
    the same samples."""
    d = len(parameters)
    low = np.array([p.low for p in parameters])
    high = np.array([p.high for p in parameters])
    if sampling == "grid":
        axes = [np.linspace(0.0, 1.0, count) for _ in parameters]
        unit = np.stack([a.ravel() for a in np.meshgrid(*axes, indexing="ij")], axis=1)
    elif sampling == "lhs":
        from scipy.stats import qmc  # scipy.stats takes a large part of a second to import

        unit = qmc.LatinHypercube(d=d, seed=seed).random(count)
    elif sampling == "sobol":
        from scipy.stats import qmc

        with warnings.catch_warnings():  # a count that is no power of two is still a good spread
            warnings.simplefilter("ignore", UserWarning)
            unit = qmc.Sobol(d=d, scramble=True, seed=seed).random(count)
    else:
        raise ValueError(f"unknown sampling {sampling!r}")
    # low + 1*(high - low) can miss high by an ulp; the grid's far edge is high itself
    # (the arithmetic of scipy.stats.qmc.scale, without importing scipy.stats for a grid)
    values = np.where(unit == 1.0, high, unit * (high - low) + low)
    return Samples(tuple(p.name for p in parameters), values, _weights(parameters, values))


def _weights(parameters, values: np.ndarray) -> np.ndarray:
    """Relative probability density at each sample, largest 1 (uniform: all 1). Summed as
    logarithms, so that densities too small for a double (a mean outside the range) still
    compare."""
    log_density = log_densities(parameters, values)
    return np.exp(log_density - log_density.max())


def log_densities(parameters, values: np.ndarray) -> np.ndarray:
    """The logarithm of the parameters' joint density at each row of ``values`` (up to a constant:
    a uniform parameter adds nothing); the weights of points added to a sample set are
    ``exp(log_densities(new) - log_densities(set).max())``."""
    log_density = np.zeros(len(values))
    if any(p.distribution == "normal" for p in parameters):
        from scipy import stats
    for i, p in enumerate(parameters):
        if p.distribution == "normal":
            log_density += stats.norm.logpdf(values[:, i], loc=p.mean, scale=p.std)
    return log_density


def design_samples(spec: Spec) -> Samples:
    return make_samples(spec.uncertain, spec.sampling, spec.samples, spec.sampling_seed)


def validation_samples(spec: Spec, count: int | None = None) -> Samples:
    """The validation set: ``validation_factor`` times finer than the design samples (a grid with
    its spacing divided by the factor, or that many times more quasi-random points, from another
    seed), or ``count`` points spread over the box when given."""
    factor = spec.validation_factor
    if count is not None:
        check_count(spec, count)
        if spec.sampling == "grid":
            return make_samples(spec.uncertain, "grid", count)
        return make_samples(spec.uncertain, spec.sampling, count, spec.sampling_seed + 1)
    finer = validation_count(spec.sampling, spec.samples, factor)
    if spec.sampling == "grid":
        return make_samples(spec.uncertain, "grid", finer)
    return make_samples(spec.uncertain, spec.sampling, finer, spec.sampling_seed + 1)


def check_count(spec: Spec, count: int, where: str = "samples") -> int:
    """The points ``count`` samples of ``spec`` make (count**d on a grid); BadInput, starting
    with ``where``, beyond ``[execution] max_samples``."""
    points = workload.points(spec.sampling, count, len(spec.uncertain))
    if points > spec.max_samples:
        raise BadInput(f"{where} {count}: {workload.largest(points)} samples exceed [execution] "
                       f"max_samples = {spec.max_samples:,} of {shown(spec.path)}; give fewer, "
                       "or raise max_samples there")
    return points


def nominal_samples(spec: Spec) -> Samples:
    """The one sample at the uncertain parameters' nominal values."""
    names = tuple(p.name for p in spec.uncertain)
    return Samples(names, np.array([[p.nominal for p in spec.uncertain]]), np.ones(1))

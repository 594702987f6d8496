"""Tasks an executor runs in a worker, where the FMU's code runs: each sample's linear model
(cosim.modes.model) for the costs and for the settle window, and modes identified from
co-simulated responses, each under the worker's time limit and named by its sample.
"""

from __future__ import annotations

from cosim.modes.model import SampleModel, SettleModel, identified_model, sample_model, settle_model


def settle_model_task(setup, parameters: dict[str, float], output: str) -> SettleModel:
    """A task for an executor: one sample's settle model, made in a worker."""
    from cosim.evaluation.runner import worker_runner
    from cosim.runtime.status import at_sample, reporting

    plant = worker_runner(setup).plant
    with reporting(at_sample(parameters, "linearizing for the settle window"),
                   setup.time_limit):
        return settle_model(plant, {**setup.parameters, **parameters}, output, setup.final)


def settle_models_task(setup, samples: list[dict[str, float]], output: str) -> list[SettleModel]:
    """A task for an executor: the settle models of several samples in one worker, each under
    the time limit and named by its sample as ``settle_model_task`` (one task per sample costs
    more in scheduling than the model itself)."""
    return [settle_model_task(setup, parameters, output) for parameters in samples]


def sample_model_task(setup, parameters: dict[str, float], output: str) -> SampleModel:
    """A task for an executor: one sample's linear model, made in a worker (the FMU's code
    runs there, not in the directing process)."""
    from cosim.evaluation.runner import worker_runner
    from cosim.runtime.status import at_sample, reporting

    plant = worker_runner(setup).plant
    with reporting(at_sample(parameters, "linearizing"), setup.time_limit):
        return sample_model(plant, {**setup.parameters, **parameters}, output, setup.final,
                            setup.energy)


def identified_model_task(setup, parameters: dict[str, float], output: str,
                          final_time: float) -> SampleModel:
    """A task for an executor: one sample's identified modes, made in a worker."""
    from cosim.evaluation.runner import worker_runner
    from cosim.runtime.status import WORKER_STATUS, at_sample, describe_sample, reporting

    plant = worker_runner(setup).plant
    describe = describe_sample(parameters)
    with reporting(at_sample(parameters, "identifying its modes"), setup.time_limit):
        return identified_model(plant, {**setup.parameters, **parameters}, output, setup.initial,
                                setup.final, final_time, describe, WORKER_STATUS.restart_clock)


def identified_or_failure_task(setup, parameters: dict[str, float], output: str,
                               final_time: float) -> SampleModel | str:
    """``identified_model_task``, or the message of the failure that stopped it (for
    --skip-failed-samples, which drops such samples)."""
    from cosim.errors import SimulationFailed

    try:
        return identified_model_task(setup, parameters, output, final_time)
    except SimulationFailed as failure:
        return str(failure)

"""What a closed loop asks of its drive, and how close its coupling comes to the exact loop.

- ``ActuatorDemand``: for one shaper at one sample (the worst), the peak actuator force over the
  manoeuvre, the time it sat at the ``limit``, and whether the driven position reached the
  final reference by T: a user sees whether the shaped move fits the drive.
- ``CouplingAccuracy``: for a loop closed at Co-Simulation communication points, the step used and the
  coupling error at T (the largest state difference) at that step and at half of it, against
  the exact Model Exchange loop where the FMU has one, else estimated from the two steps
  (Richardson, the error being first order in the step).

Both run in the workers, as tasks over a cosim.evaluation.runner.RunSetup with a controller.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from cosim.shapers.filter import Shaper

__all__ = ["ActuatorDemand", "CouplingAccuracy", "demand_task", "coupling_task", "REACH_FRACTION"]

# A saturated loop "reaches" the reference when the driven position ends within this fraction
# of the move of it at T.
REACH_FRACTION = 0.01


@dataclass(frozen=True)
class ActuatorDemand:
    """The actuator's demand over one run to T (``parameters``: the sample's)."""

    parameters: dict[str, float]
    peak: float  # max |u| over the run [the actuator's unit]
    saturated_time: float  # seconds at the limit
    position_error: float  # |position(T) - r(T)|
    limit: float | None
    move: float  # |final - initial|

    @property
    def reached(self) -> bool:
        """Whether the driven position ended within REACH_FRACTION of the move of r(T)."""
        return self.position_error <= REACH_FRACTION * self.move

    @property
    def short_of_reference(self) -> bool:
        """A saturated loop that did not reach the reference by T."""
        return self.limit is not None and self.saturated_time > 0 and not self.reached


@dataclass(frozen=True)
class CouplingAccuracy:
    """The Co-Simulation coupling error at T at ``step`` and ``step / 2``."""

    step: float
    error: float
    half_step_error: float
    against: str  # "the Model Exchange loop" or "the half-step run (Richardson)"
    restores: bool  # whether the FMU can get and set its state (restarts of a design's runs)

    @property
    def order(self) -> float:
        """log2 of the error ratio: 1 for a force held over each step."""
        if not (self.error > 0 and self.half_step_error > 0):
            return float("nan")
        return float(np.log2(self.error / self.half_step_error))


def demand_task(setup, shaper: Shaper, parameters: dict[str, float],
                stop_time: float) -> ActuatorDemand:
    """A task for an executor: the actuator demand of ``shaper`` at ``parameters``."""
    from cosim.evaluation.runner import worker_runner
    from cosim.runtime.status import at_sample, reporting

    loop = worker_runner(setup).plant
    loop.set_parameters({**setup.parameters, **parameters})
    with reporting(at_sample(parameters, "finding its actuator demand"), setup.time_limit):
        result = loop.run(shaper, stop_time=stop_time, initial=setup.initial, final=setup.final)
    controller = loop.current_controller()
    position = result[controller.position]
    return ActuatorDemand(dict(parameters), result.actuator_peak, result.saturated_time,
                          abs(position - result.reference), controller.limit,
                          abs(setup.final - setup.initial))


def coupling_task(setup, shaper: Shaper, parameters: dict[str, float],
                  stop_time: float) -> CouplingAccuracy:
    """A task for an executor: the coupling error of the Co-Simulation loop at ``parameters``."""
    from cosim.control.loop import open_plant
    from cosim.evaluation.runner import worker_runner
    from cosim.runtime.status import at_sample, reporting

    loop = worker_runner(setup).plant
    loop.set_parameters({**setup.parameters, **parameters})
    controller, original = loop.current_controller(), loop.controller
    step = loop.step(controller)
    names = list(loop.states)
    with reporting(at_sample(parameters, "measuring its coupling error"), setup.time_limit * 3):
        finals = []
        for h in (step, step / 2):
            loop.controller = dataclasses.replace(original, step=h)
            try:
                finals.append(loop.run(shaper, stop_time, setup.initial, setup.final))
            finally:
                loop.controller = original
        if "ModelExchange" in loop.kinds:
            exact_loop = open_plant(loop.path, controller, setup.energy, interface="ModelExchange",
                                    tolerance=setup.tolerance)
            with exact_loop:
                exact_loop.set_parameters(loop.parameter_values)
                exact = exact_loop.run(shaper, stop_time, setup.initial, setup.final)
            errors = [max(abs(f.states[n] - exact.states[n]) for n in names) for f in finals]
            against = "the Model Exchange loop"
        else:
            difference = max(abs(finals[0].states[n] - finals[1].states[n]) for n in names)
            errors = [2 * difference, difference]  # e(h) - e(h/2) = e(h)/2 at order one
            against = "the half-step run (Richardson, order one)"
    return CouplingAccuracy(step, errors[0], errors[1], against, loop.plant.can_restore())


def measure_demands(session, labelled: list[tuple[str, str, Shaper]], evaluations: dict, samples
            ) -> tuple[dict[str, ActuatorDemand], CouplingAccuracy | None]:
    """Each shaper's actuator demand at its worst sample of ``evaluations`` (label ->
    its evaluation over ``samples``, cosim.robust.sampling.Samples), and, for a loop through
    Co-Simulation, the coupling error of the first shaper at the nominal parameters."""
    spec = session.spec
    calls, labels = [], []
    for label, _, shaper in labelled:
        evaluation = evaluations[label]
        worst = int(np.argmax(evaluation.performance))
        parameters = samples.parameters(worst)
        calls.append((demand_task, (session.setup, shaper, parameters, evaluation.stop_time)))
        labels.append(label)
    coupled = session.plant.interface == "CoSimulation"
    if coupled:
        _, _, first = labelled[0]
        calls.append((coupling_task, (session.setup, first, spec.nominal,
                                      session.stop_time(first))))
    results = session.executor.run_tasks(calls)
    demand = dict(zip(labels, results[: len(labels)]))
    return demand, (results[-1] if coupled else None)



def short_note(label: str, d: ActuatorDemand) -> str:
    """The report's sentence for a saturated loop that did not reach the reference by T."""
    where = ", ".join(f"{k} = {v:g}" for k, v in d.parameters.items())
    return (f"{label}: the drive saturates (|u| at the limit {d.limit:g} for "
            f"{d.saturated_time:.3g} s) and cannot reach the reference by T: the driven position "
            f"ends {d.position_error:.3g} from it at {where}; raise the limit or the final time")

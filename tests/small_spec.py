"""A small oscillator design spec for tests that run whole designs: four samples, a
four-impulse filter, few starts and iterations, so a design takes seconds."""

TEMPLATE = """
[plant]
fmu = "{fmu}"
output = "y"
performance = "F"
energy = "E"
[parameters]
kp = 5.0
kd = 0.1
[uncertainty]
samples = 4
validation_factor = 2
[uncertainty.parameters.k]
range = [{low}, {high}]
nominal = 1.0
[manoeuvre]
final_time = 12.0
[filter]
impulses = 4
min_spacing = {spacing}
[design]
methods = [{methods}]
starts = {starts}
seed = {seed}
max_iterations = {iterations}
[execution]
time_limit = {time_limit}
"""


def small_spec(fmu, seed=5, low=0.7, high=1.3, methods=("modal", "direct"), starts=3,
               iterations=15, spacing=0.5, time_limit=60, settle_window=None) -> str:
    """``settle_window``: seconds, for FMUs cosim cannot linearize (Co-Simulation only)."""
    text = TEMPLATE.format(fmu=fmu, seed=seed, low=low, high=high, spacing=spacing,
                           methods=", ".join(f'"{m}"' for m in methods), starts=starts,
                           iterations=iterations, time_limit=time_limit)
    if settle_window is not None:
        text = text.replace("final_time = 12.0\n",
                            f"final_time = 12.0\nsettle_window = {settle_window}\n")
    return text

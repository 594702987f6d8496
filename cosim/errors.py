"""The two kinds of failure the command line tells apart (exit statuses 1 and 2)."""


class CosimError(Exception):
    """Base of cosim's own errors; the message is meant for the user, in one line."""

    exit_code = 1


class BadInput(CosimError):
    """The user's input cannot be used: a missing or malformed file, an unknown name, a bad value,
    an FMU that cannot be used. The command line exits with status 2."""

    exit_code = 2


class SimulationFailed(CosimError):
    """A failure after a valid start, such as the FMU reporting an error mid-run. Exit status 1."""

    exit_code = 1

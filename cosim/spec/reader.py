"""The design spec: one TOML file naming the plant, its uncertainty, the manoeuvre, the filter, the
methods and how to run them. Paths in it are relative to the spec's own folder.

Every problem is a ``BadInput`` naming the file, the key and its line (cosim.spec.schema.Reader),
so that a user can go straight to what to fix. ``load_spec`` checks the file on its own, one table
at a time (cosim.spec.tables); ``check_against`` checks it against the FMU it names (variables
exist, ranges inside the FMU's declared min/max).
"""

from __future__ import annotations

from pathlib import Path

from cosim.common.files import is_utf8, shown
from cosim.common.toml import read_toml
from cosim.errors import BadInput
from cosim.spec import tables
from cosim.spec.model import Spec
from cosim.spec.schema import Reader
from cosim.spec.tables import MAX_SECONDS

__all__ = ["MAX_SECONDS", "load_spec"]


def load_spec(path: str | Path) -> Spec:
    """Read and check a spec file on its own (not yet against its FMU).

    Every key is checked for its type and its bounds, and the work the spec asks for is
    estimated against the ``[execution]`` limits (cosim.spec.workload), so that a spec that cannot
    run, or would run out of memory or time, is refused before any work starts. The tables are
    checked against their schemas first, then read one by one; a mistake is reported in that
    order, so the first one found is the one named.

    Raises
    ------
    BadInput
        naming the file, the key and its line, for anything that cannot be used.
    """
    path = Path(path)
    try:
        absolute = path.resolve()
    except RuntimeError:  # a loop of symbolic links: read_toml says so in its words
        absolute = path
    if not is_utf8(absolute):
        raise BadInput(f"{shown(absolute)}: the spec's path is not UTF-8; cosim writes it "
                       "into its results, so rename the folder or the file")
    text, document = read_toml(path, "spec")
    reader = Reader(path, text)
    checked = tables.check_tables(reader, document)
    parameters = tables.read_parameters(reader, document.get("parameters", {}))
    plant = tables.read_plant(reader, checked["plant"], path.parent)
    uncertain = tables.read_uncertain(reader, checked["uncertainty"]["parameters"], parameters)
    controller = tables.read_controller(reader, document.get("controller"), plant["input"],
                                        uncertain, float(checked["manoeuvre"]["final_time"]))
    uncertainty = tables.read_uncertainty(reader, checked["uncertainty"])
    limits = tables.read_limits(reader, checked["execution"])
    tables.check_samples(reader, uncertainty, len(uncertain), limits["max_samples"])
    manoeuvre = tables.read_manoeuvre(reader, checked["manoeuvre"])
    filter_ = tables.read_filter(reader, checked["filter"], manoeuvre["final_time"])
    design = tables.read_design(reader, checked["design"], path.parent)
    tables.check_work(reader, uncertainty, design, filter_["impulses"], len(uncertain),
                      limits["max_work"])
    execution = tables.read_execution(reader, checked["execution"])
    return Spec(path=path, **plant, parameters=parameters, uncertain=uncertain, **uncertainty,
                **manoeuvre, **filter_, **design, **execution, controller=controller, **limits,
                extra={"text": text})

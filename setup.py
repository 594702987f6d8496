"""Build hook: the wheel carries the bundled example plants and specs as package data.

The bundled FMUs (fmus/*.fmu), their sources (fmus/src/: C, Modelica and modelDescription.xml)
and the specs (specs/, with the paper's shapers in specs/paper/) live at the top of the
repository, where the Quick start and the tests use them. A wheel copies them into
``cosim/bundled/`` with the same layout, so the specs' relative paths (``../fmus/...``,
``paper/...``) hold there too; ``cosim examples DIR`` copies them out. An editable install reads
them from the repository instead. Everything else is in pyproject.toml.
"""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent
# (folder at the top of the repository, the files of it to ship)
BUNDLED = (
    ("fmus", ("*.fmu", "src/*/*.c", "src/*/*.h", "src/*/*.mo", "src/*/modelDescription.xml",
              "src/*/sources/*.c", "src/*/sources/*.h")),
    ("specs", ("*.toml", "paper/*.toml")),
)


class BuildWithExamples(build_py):
    """build_py, then the bundled examples copied into the built package."""

    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return  # an editable install reads them from the repository
        target = Path(self.build_lib) / "cosim" / "bundled"
        for folder, patterns in BUNDLED:
            for pattern in patterns:
                for source in sorted((HERE / folder).glob(pattern)):
                    destination = target / folder / source.relative_to(HERE / folder)
                    destination.parent.mkdir(parents=True, exist_ok=True)
                    shutil.copyfile(source, destination)


setup(cmdclass={"build_py": BuildWithExamples})

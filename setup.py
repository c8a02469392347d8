"""The package's one build step beyond pyproject.toml: the default scenarios and studies (kept
at the top of the repository, where the commands and docs name them) are copied into the wheel
as package data, ``cosim/app/data/scenarios`` and ``cosim/app/data/studies``, where
:func:`cosim.app.robot.project_files` finds them in an installed package. An editable install
reads them from the checkout itself."""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent
#: the folders copied, and the files of each (no caches, no outputs)
DATA = {"scenarios": ("*.toml",), "studies": ("*.toml", "*.py")}


class BuildPyWithData(build_py):
    """``build_py`` that also copies :data:`DATA` into ``cosim/app/data/``."""

    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return  # the checkout's own folders are read
        target = Path(self.build_lib) / "cosim" / "app" / "data"
        for folder, patterns in DATA.items():
            src = ROOT / folder
            if not src.is_dir():
                raise SystemExit(f"setup.py: {src} is missing: the package needs its {folder}")
            dest = target / folder
            dest.mkdir(parents=True, exist_ok=True)
            for pattern in patterns:
                for f in sorted(src.glob(pattern)):
                    shutil.copyfile(f, dest / f.name)


setup(cmdclass={"build_py": BuildPyWithData})

"""Packaging beyond what pyproject.toml can say: the repository's ``config/`` folder becomes the
top-level package ``gdgaco_mav_config``, so the wheel ships the defaults, vehicle profiles and
example scenarios from the one place they are edited (no copy inside ``gdgaco_mav/`` that could
drift). It sits beside ``gdgaco_mav`` in site-packages as ``config/`` sits beside it in the
repository, so relative paths between them (a scenario's ``../../gdgaco_mav/data/...``) hold in
both. ``gdgaco_mav.config`` reads it through importlib.resources. Metadata lives in pyproject.toml.
"""

from pathlib import Path

from setuptools import find_packages, setup

HERE = Path(__file__).parent
CONFIG, PKG = "config", "gdgaco_mav_config"
# every folder under config/ is a data folder of the package (vehicles/, scenarios/, ...)
DATA_DIRS = sorted(p.name for p in (HERE / CONFIG).iterdir() if p.is_dir() and not p.name.startswith(("_", ".")))

setup(
    packages=find_packages(include=["gdgaco_mav", "gdgaco_mav.*"]) + [PKG] + [f"{PKG}.{d}" for d in DATA_DIRS],
    package_dir={PKG: CONFIG},
    package_data={"gdgaco_mav": ["data/*", "data/**/*"], PKG: ["*.toml"]} | {f"{PKG}.{d}": ["*.toml"] for d in DATA_DIRS},
)

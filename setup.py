"""Packaging beyond what pyproject.toml can say: the repository's ``config/`` folder becomes the
package ``gdgaco_mav.defaults``, so the wheel ships the defaults, vehicle profiles and example
scenarios from the one place they are edited (no copy inside ``gdgaco_mav/`` that could drift).
``gdgaco_mav.config`` reads them through importlib.resources. Metadata lives in pyproject.toml.
"""

from pathlib import Path

from setuptools import find_packages, setup

HERE = Path(__file__).parent
CONFIG = "config"
# every folder under config/ is a data folder of gdgaco_mav.defaults (vehicles/, scenarios/, ...)
DATA_DIRS = sorted(p.name for p in (HERE / CONFIG).iterdir() if p.is_dir() and not p.name.startswith(("_", ".")))

setup(
    packages=find_packages(include=["gdgaco_mav*"]) + ["gdgaco_mav.defaults"]
    + [f"gdgaco_mav.defaults.{d}" for d in DATA_DIRS],
    package_dir={"gdgaco_mav.defaults": CONFIG},
    package_data={"gdgaco_mav": ["data/*", "data/**/*"], "gdgaco_mav.defaults": ["*.toml"]}
    | {f"gdgaco_mav.defaults.{d}": ["*.toml"] for d in DATA_DIRS},
)

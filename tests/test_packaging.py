"""The package list in pyproject.toml covers every package of the checkout.

An editable install hides a missing entry; a plain ``pip install .`` (as CI does) would
leave that package out.  This test reads the real files.
"""

import sys
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]


def test_every_package_is_listed():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(cfg["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for top in ("odrc", "hil")
             for p in (ROOT / top).rglob("__init__.py")}
    assert found - listed == set(), f"packages missing from pyproject.toml: {sorted(found - listed)}"
    assert "odrc.mjcf" in listed and cfg["package-dir"]["odrc.mjcf"] == "mjcf"
    assert any((ROOT / "mjcf").glob("*.xml"))


def test_scenarios_and_models_are_package_data():
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    assert data["odrc.scenarios"] == ["*.toml"] and data["odrc.mjcf"] == ["*.xml"]

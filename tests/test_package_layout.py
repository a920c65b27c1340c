"""The installed layout: one ``sonographer`` namespace, no run-time path tricks, and the tests import
the package that pip installed (regular or editable), never a stray copy of the source tree."""

import importlib
import json
from importlib import metadata
from pathlib import Path

import pytest

import sonographer

# The subpackages that pyproject.toml maps into the namespace, and a module each must hold.
MAPPED = {
    "sonographer.systems": "hybrid_controller",
    "sonographer.diagrams": "station",
    "sonographer.models": "networks",
    "sonographer.sdf": None,
}


def _installed_root() -> Path:
    """Where pip put the package: the project folder of an editable install, else site-packages."""
    dist = metadata.distribution("sonographer")
    direct_url = dist.read_text("direct_url.json")
    if direct_url and json.loads(direct_url).get("dir_info", {}).get("editable"):
        url = json.loads(direct_url)["url"]
        assert url.startswith("file://"), url
        return Path(url[len("file://"):]).resolve()
    return Path(dist.locate_file("sonographer")).resolve().parent


def test_no_second_copy_of_the_package():
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("sonographer.sonographer")
    assert len(list(sonographer.__path__)) == 1


def test_the_tests_import_the_installed_package():
    root = _installed_root()
    here = Path(sonographer.__file__).resolve()
    assert here.is_relative_to(root), f"imported {here}, but pip installed sonographer under {root}"


@pytest.mark.parametrize("package, module", MAPPED.items())
def test_mapped_subpackages_import_under_the_namespace(package, module):
    imported = importlib.import_module(package)
    folder = Path(imported.__file__).resolve().parent
    assert folder.name == package.rsplit(".", 1)[1]
    if module is not None:
        assert importlib.import_module(f"{package}.{module}").__name__ == f"{package}.{module}"


def test_package_data_is_installed():
    sdf = Path(importlib.import_module("sonographer.sdf").__file__).parent
    assert (sdf / "iiwa7.sdf").is_file()
    scenarios = Path(importlib.import_module("sonographer.scenarios").__file__).parent
    assert (scenarios / "default.yaml").is_file()
    checkpoints = Path(importlib.import_module("sonographer.models").__file__).parent / "checkpoints"
    assert sorted(p.name for p in checkpoints.glob("*.pt")), "no shipped checkpoint installed"

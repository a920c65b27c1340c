"""Built-in scenario YAML files (package data); see :func:`scenario_path`."""

from importlib import resources
from pathlib import Path


def scenario_path(name: str) -> Path:
    """Returns the path of the built-in scenario ``name`` (with or without ``.yaml``)."""
    if not name.endswith(".yaml"):
        name += ".yaml"
    return Path(str(resources.files(__name__).joinpath(name)))

"""Drake model files authored for sonographer, loadable as ``package://sonographer/<file>``."""

from importlib import resources
from pathlib import Path


def sdf_dir() -> Path:
    """The folder holding the model files and ``package.xml``."""
    return Path(str(resources.files(__name__)))

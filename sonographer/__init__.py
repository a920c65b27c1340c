"""sonographer: an intelligent robotic sonographer in Drake.

Learns a reward for B-mode images from a few sub-optimal expert demonstrations (PTR, GPSR, MI-GPSR;
Jiang, Bi et al., IJRR 2024) and uses it to navigate a simulated KUKA LBR iiwa 7 holding a linear
probe to the standard plane.  SI units inside (m, rad, N, s); mm and degrees only at the edges.
"""

__version__ = "0.1.0"


def _extend_path_in_source_checkout() -> None:
    """Lets ``sonographer.systems`` & co. import from a source checkout too.

    Installed, ``systems/``, ``diagrams/``, ``models/`` and ``sdf/`` live inside this package (see
    ``package-dir`` in pyproject.toml).  In a source checkout they sit beside this folder, and
    ``python -m pytest`` from the repository root imports this folder rather than the installed
    package, so the checkout's root joins the package path.  Installed copies are left alone.
    """
    from pathlib import Path

    here = Path(__file__).resolve().parent
    root = here.parent
    if (root / "pyproject.toml").is_file() and (root / "systems").is_dir() and not (here / "systems").exists():
        __path__.append(str(root))  # noqa: F821 - the package's own __path__


_extend_path_in_source_checkout()

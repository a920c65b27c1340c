"""Which torch device a command computes on: ``--device auto|cpu|cuda``.

The CPU is the default (the tested path); ``auto`` takes the GPU when torch sees one; ``cuda`` asks for
it and is refused with one line when there is none.
"""

from __future__ import annotations

from sonographer.errors import SonographerError

DEVICE_CHOICES = ("auto", "cpu", "cuda")
DEFAULT_DEVICE = "cpu"


def resolve_device(name: str = DEFAULT_DEVICE) -> str:
    """"cpu" or "cuda" for a ``--device`` value.

    Raises:
        SonographerError: ``cuda`` without a CUDA device, or an unknown name.
    """
    if name not in DEVICE_CHOICES:
        raise SonographerError(f"--device {name!r}: use one of {', '.join(DEVICE_CHOICES)}")
    if name == "cpu":
        return "cpu"
    import torch

    available = torch.cuda.is_available()
    if name == "cuda" and not available:
        raise SonographerError("--device cuda: torch finds no CUDA device on this machine; use --device cpu "
                               "(the default) or --device auto")
    return "cuda" if available else "cpu"


def add_device_argument(parser, what: str = "reward scoring") -> None:
    """Adds ``--device auto|cpu|cuda`` (default cpu) to an argparse parser."""
    parser.add_argument("--device", choices=DEVICE_CHOICES, default=DEFAULT_DEVICE,
                        help=f"where {what} runs: cpu (default), cuda (refused without a CUDA device) or auto "
                             "(cuda when torch finds one)")

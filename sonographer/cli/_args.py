"""Reusable argparse ``type=`` helpers and a memory-estimate check for the CLI modules.

A ``type=`` helper that rejects its text raises :class:`argparse.ArgumentTypeError`, so that argparse
prints ``sonographer <cmd>: error: argument --x: <why>`` and exits with code 2 before any work starts.
Each helper is a small callable object (not a closure) so that ``--help`` and error messages can show
what it accepts.

:func:`check_memory` refuses a request whose estimated allocation exceeds :data:`MEMORY_LIMIT_BYTES`,
raising :class:`~sonographer.errors.SonographerError` (one line, exit code 2) that states the estimate.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

from sonographer.errors import SonographerError

MEMORY_LIMIT_BYTES = 4 * 1024**3
"""Largest estimated allocation a single CLI request may make (4 GiB)."""

MAX_SEED = 2**32 - 1
"""Largest seed: numpy, torch and the recording's per-demonstration seeds all accept 0 .. 2**32 - 1."""

MAX_IMAGE_SIDE = 4096
"""Largest image side (rows or columns) in pixels of any command that renders or loads images."""


def _format(value: float) -> str:
    return f"{value:g}"


@dataclass(frozen=True)
class FiniteFloat:
    """``type=`` for a finite float, optionally within a range.

    Attributes:
        low, high: bounds (None: unbounded on that side), in the flag's own unit.
        low_open, high_open: the bound itself is excluded.
        unit: appended to messages (e.g. "dB"), may be empty.
    """

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    unit: str = ""

    def describe(self) -> str:
        """The accepted range in words, e.g. ``a finite number in (0, 1]``."""
        if self.low is None and self.high is None:
            return "a finite number"
        left = "-inf" if self.low is None else _format(self.low)
        right = "inf" if self.high is None else _format(self.high)
        lb = "(" if self.low is None or self.low_open else "["
        rb = ")" if self.high is None or self.high_open else "]"
        return f"a finite number in {lb}{left}, {right}{rb}" + (f" {self.unit}" if self.unit else "")

    def __call__(self, text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number; give {self.describe()}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{text} is not finite; give {self.describe()}")
        too_low = self.low is not None and (value < self.low or (self.low_open and value == self.low))
        too_high = self.high is not None and (value > self.high or (self.high_open and value == self.high))
        if too_low or too_high:
            raise argparse.ArgumentTypeError(f"{text} is out of range; give {self.describe()}")
        return value

    def __repr__(self) -> str:  # argparse shows repr(type) in some messages
        return self.describe()


@dataclass(frozen=True)
class IntRange:
    """``type=`` for a whole number within ``[low, high]`` (None: unbounded on that side)."""

    low: int | None = None
    high: int | None = None
    what: str = "a whole number"

    def describe(self) -> str:
        if self.low is not None and self.high is not None:
            return f"{self.what} in [{self.low}, {self.high}]"
        if self.low is not None:
            return f"{self.what} >= {self.low}"
        if self.high is not None:
            return f"{self.what} <= {self.high}"
        return self.what

    def __call__(self, text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number; give {self.describe()}") from None
        if (self.low is not None and value < self.low) or (self.high is not None and value > self.high):
            raise argparse.ArgumentTypeError(f"{text} is out of range; give {self.describe()}")
        return value

    def __repr__(self) -> str:
        return self.describe()


seed = IntRange(0, MAX_SEED, "a seed")
"""``type=`` for seeds: 0 .. 2**32 - 1."""

positive_int = IntRange(1, None, "a whole number")
"""``type=`` for counts that must be at least 1."""

non_negative_int = IntRange(0, None, "a whole number")
"""``type=`` for counts that may be 0."""

image_side = IntRange(2, MAX_IMAGE_SIDE, "an image side in pixels")
"""``type=`` for --rows / --cols: 2 .. 4096 pixels (the full image is checked by :func:`check_memory`)."""

probability = FiniteFloat(0.0, 1.0)
"""``type=`` for a probability in [0, 1]."""

significance = FiniteFloat(0.0, 1.0, low_open=True, high_open=True)
"""``type=`` for a significance level in (0, 1)."""

learning_rate = FiniteFloat(0.0, 1.0, low_open=True)
"""``type=`` for an optimizer learning rate in (0, 1]."""

gain_db = FiniteFloat(0.0, 120.0, unit="dB")
"""``type=`` for a display gain: 0 .. 120 dB (the presets use 66, the unseen vessel 48; beyond 120 dB every
pixel is white for any echo the simulator makes)."""


IMAGE_WORK_BYTES_PER_PIXEL = 64 * 8
"""The B-mode simulator's floating-point work arrays per image pixel, bytes (about 64 float64 values)."""


def check_value(flag: str, value, accept) -> None:
    """Applies a ``type=`` helper ``accept`` to a value already parsed (for flags checked in a handler, so that
    the refusal is one :class:`SonographerError` line with exit code 2); raises it with argparse's wording."""
    try:
        accept(str(value))
    except argparse.ArgumentTypeError as error:
        raise SonographerError(f"argument {flag}: {error}") from None


def one_line_errors(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Makes ``parser`` report a usage error as one line ``<prog>: error: <why> (see <prog> --help)`` with exit
    code 2, instead of the usage text followed by the error; returns ``parser``."""

    def error(message: str):
        parser.exit(2, f"{parser.prog}: error: {message} (see {parser.prog} --help)\n")

    parser.error = error  # type: ignore[method-assign]
    return parser


def format_bytes(nbytes: float) -> str:
    """``nbytes`` as a short human-readable figure, e.g. ``149.0 GiB``."""
    for unit, scale in (("GiB", 1024**3), ("MiB", 1024**2), ("KiB", 1024)):
        if nbytes >= scale:
            return f"{nbytes / scale:.1f} {unit}"
    return f"{int(nbytes)} B"


def check_memory(nbytes: float, what: str, limit: float = MEMORY_LIMIT_BYTES) -> None:
    """Raises :class:`SonographerError` when ``nbytes`` (an estimate of what the request allocates) exceeds
    ``limit``; ``what`` names the request in the message (e.g. ``"--rows 100000 --cols 100000"``)."""
    if not math.isfinite(nbytes) or nbytes > limit:
        raise SonographerError(f"{what} would need about {format_bytes(nbytes)} of memory, more than the "
                               f"{format_bytes(limit)} limit; ask for less")

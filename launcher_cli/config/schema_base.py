"""The config schema's base: the strict model every section derives from, the number
types, the size limits and the checks of ordered lists that the sections share.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

__all__ = [
    "Pos", "NonNeg", "Fraction", "MAX_SEED", "Seed", "MAX_SLICES", "MAX_SAMPLE_RATE_HZ",
    "SPEED_OF_SOUND_RANGE_M_S", "Strict", "ordered_bounds", "increasing",
]


Pos = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]
Fraction = Annotated[float, Field(ge=0, le=1)]
#: a seed of numpy's SeedSequence (and of scipy's legacy RandomState): 0 .. 2**32 - 1
MAX_SEED = 2**32 - 1
Seed = Annotated[int, Field(ge=0, le=MAX_SEED)]
#: most time slices of an analysis: each is a full model (mesh, modes, loops) to build
MAX_SLICES = 500
#: the flight computer's fastest sample rate: the sampled loop's state and the frequency
#: grids up to its Nyquist frequency grow with it [Hz]
MAX_SAMPLE_RATE_HZ = 10_000.0
#: the speed of sound a flight-point table's velocity / Mach may imply: the US76
#: atmosphere's 275..340 m/s below 86 km, with margin for a warmer or colder day [m/s]
SPEED_OF_SOUND_RANGE_M_S = (200.0, 450.0)


class Strict(BaseModel):
    """Every config model: unknown keys are errors, numbers finite, and types strict (pydantic
    strict mode: ``true`` is not an integer, ``"0.05"`` is not a number; an integer is
    accepted where a float is expected)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_default=True,
                              populate_by_name=True, strict=True)


def ordered_bounds(name: str, b: list[float], strict: bool = True) -> list[float]:
    """A [lower, upper] pair: lower below upper (or equal, a fixed value, if not strict)."""
    if len(b) == 2 and ((b[0] >= b[1]) if strict else (b[0] > b[1])):
        raise ValueError(f"{name}: x_l = {b[0]} {'>=' if strict else '>'} x_u = {b[1]}: the "
                         "lower bound must be below the upper")
    return b


def increasing(name: str, xs: list[float], strict: bool = True) -> list[float]:
    for a, b in zip(xs, xs[1:], strict=False):
        if (b <= a) if strict else (b < a):
            raise ValueError(f"{name} must be {'strictly ' if strict else ''}increasing "
                             f"({a} is followed by {b})")
    return xs

"""Observation layouts declared once: a task's list of slots.

A slot is one quantity of the observation vector (the position, the target gate's corners, the
last action): its name, its components, what it means, and the config flags that turn it on. A
task's list of slots, in the order the kernel writes them, is the one place its layout is stated:
`width` gives `num_obs`, `columns` the column each slot starts at (the kernel reads them from a
struct of ints generated from the same list), and the C export's header and `play.py --export`'s
docs print the slots' names and docs.
"""

from __future__ import annotations

import types
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import warp as wp

XYZ = ("_X", "_Y", "_Z")
WXYZ = ("_W", "_X", "_Y", "_Z")


@dataclass(frozen=True)
class Slot:
    """Consecutive observation columns of one quantity."""

    name: str
    """Identifier (the kernel's field of the columns struct)."""
    components: tuple[str, ...]
    """Suffixes of the components' C names (`_X`); ("",) for a scalar. The width is their count."""
    doc: str
    """Meaning, unit and frame."""
    flags: tuple[str, ...] = ()
    """Boolean config fields that must all be set for the slot to be observed (none: always)."""
    c_name: str = ""
    """Prefix of the C names (default: the name in capitals)."""

    @property
    def width(self) -> int:
        return len(self.components)

    @property
    def c_prefix(self) -> str:
        return self.c_name or self.name.upper()

    @property
    def c_names(self) -> list[str]:
        return [self.c_prefix + c for c in self.components]

    def on(self, flags: Any) -> bool:
        """Whether the slot is observed under the boolean attributes of `flags` (a config section)."""
        return all(getattr(flags, f) for f in self.flags)


def active(slots: Sequence[Slot], flags: Any = None) -> list[Slot]:
    """The slots observed when the boolean attributes of `flags` (a config section) are as set."""
    return [s for s in slots if s.on(flags)]


def width(slots: Sequence[Slot]) -> int:
    """Columns of a list of observed slots (`num_obs`)."""
    return sum(s.width for s in slots)


def describe(slots: Sequence[Slot]) -> list[str]:
    """One line per slot: its columns, C name and meaning (`obs[13..15] GATE: ...`)."""
    lines, start = [], 0
    for s in slots:
        where = f"obs[{start}]" if s.width == 1 else f"obs[{start}..{start + s.width - 1}]"
        lines.append(f"{where:<12} {s.c_prefix}: {s.doc}")
        start += s.width
    return lines


def columns_struct(name: str, slots: Sequence[Slot], module: str) -> Any:
    """A `wp.struct` with one int per slot: the column at which the slot starts (-1: not observed)."""
    cls = types.new_class(name, (), {}, lambda ns: ns.update(__annotations__={s.name: int for s in slots}))
    cls.__module__ = module
    cls.__doc__ = f"Observation columns of {', '.join(s.name for s in slots)} (-1: not observed)."
    return wp.struct(cls)


def columns(struct: Any, slots: Sequence[Slot], flags: Any) -> Any:
    """The columns struct of `slots` under the flags of `flags`."""
    out = struct()
    col = 0
    for s in slots:
        on = s.on(flags)
        setattr(out, s.name, col if on else -1)
        col += s.width if on else 0
    return out

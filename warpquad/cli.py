"""Helpers shared by train.py and play.py: device choice and one-line errors."""

from __future__ import annotations

import argparse
import os
import sys
import traceback

from warpquad.errors import WarpquadError


def add_override_argument(p: argparse.ArgumentParser, example: str) -> None:
    """The repeatable `--set section.key=value` config override of train.py and play.py."""
    p.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help=f"config override, {example}"
    )


def pick_device(requested: str | None) -> str:
    """Default to cuda when a GPU is usable, else cpu; refuse cuda without a GPU."""
    import torch
    import warp as wp

    if requested is None:
        return "cuda" if torch.cuda.is_available() and wp.is_cuda_available() else "cpu"
    from warpquad.sim import warp_device

    warp_device(requested)  # raises a clear error for cuda without a GPU
    return requested


def fail(e: BaseException) -> int:
    """One line on stderr and exit code 2 for the project's own errors (bad input); anything else
    is a bug and is re-raised with its traceback."""
    if isinstance(e, WarpquadError):
        print(f"error: {e}", file=sys.stderr)
        if os.environ.get("WARPQUAD_DEBUG"):
            traceback.print_exc()
        return 2
    raise e

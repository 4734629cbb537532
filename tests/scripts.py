"""Loading a front end or bench script (not a package module) as a module, for the tests."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parent.parent


def load_script(relpath: str, register: bool = False) -> ModuleType:
    """The script at ROOT/relpath, executed afresh as a module named after its file.

    `register` puts it in sys.modules first, which a script needs when its dataclasses resolve
    their annotations through their module.
    """
    path = ROOT / relpath
    spec = importlib.util.spec_from_file_location(path.stem, path)
    mod = importlib.util.module_from_spec(spec)
    if register:
        sys.modules[path.stem] = mod
    spec.loader.exec_module(mod)
    return mod

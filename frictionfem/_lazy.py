"""Names a package exports without importing the modules that define them until first use
(PEP 562 module ``__getattr__``), so that importing the package stays cheap: numba, scipy and
matplotlib load with the model that needs them, not with ``import frictionfem``."""

from __future__ import annotations

import importlib
from typing import Callable


def lazy_exports(package: str, homes: dict[str, str]) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for the package ``package`` whose public name ``n`` lives in the
    submodule ``homes[n]`` (relative, e.g. ``".block.config"``); a name is imported on first access
    and then cached in the package's namespace."""

    def __getattr__(name: str):
        try:
            home = homes[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        value = getattr(importlib.import_module(home, package), name)
        setattr(importlib.import_module(package), name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(importlib.import_module(package))) | set(homes))

    return __getattr__, __dir__

"""Lazy package attributes: a package names what it hands on, and the module
holding each name is imported on first use (PEP 562 ``__getattr__``), so that
importing the package stays cheap (no MuJoCo, trimesh or numba at start-up)."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterable, Mapping
from typing import Any

__all__ = ["lazy_getattr"]


def lazy_getattr(package: str, names: Mapping[str, str], namespace: dict[str, Any], *,
                 submodules: Iterable[str] = ()) -> Callable[[str], Any]:
    """A module ``__getattr__`` for ``package``.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    names : mapping of str to str
        Attribute name → the module that defines it.
    namespace : dict
        The package's ``globals()``: a name, once loaded, is stored there, so
        later look-ups no longer reach ``__getattr__``.
    submodules : iterable of str, optional
        Submodule names handed on as modules (``package.sub`` imported on use).

    Returns
    -------
    callable
        ``__getattr__(name)``, raising AttributeError for a name it does not know.
    """
    subs = frozenset(submodules)

    def __getattr__(name: str) -> Any:
        if name in subs:
            return importlib.import_module(f"{package}.{name}")
        module = names.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        namespace[name] = value
        return value

    return __getattr__

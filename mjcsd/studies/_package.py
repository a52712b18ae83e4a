"""The lazy namespace each study package presents: ``mjcsd.studies.<study>.<name>`` finds a name in the
package's modules on first use, so importing the package imports none of them (a sweep worker that
needs only ``<study>.run`` loads no pandas or matplotlib), while the names callers used when each study
was one module keep working."""

from __future__ import annotations

import importlib
import sys
from typing import Any, Callable, Mapping, Sequence


def lazy_namespace(package: str, modules: Sequence[str], forwarded: Mapping[str, str] | None = None
                   ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for `package`: its submodules `modules` by name, the names in
    `forwarded` from the module each maps to (a command line that moved to `mjcsd.cli`), and any
    other public name of its submodules, looked up in `modules` order."""
    modules = tuple(modules)
    forwarded = dict(forwarded or {})

    def __getattr__(name: str) -> Any:
        if name in modules:
            return importlib.import_module(f"{package}.{name}")
        if name in forwarded:
            return getattr(importlib.import_module(forwarded[name]), name)
        for module in modules:
            namespace = vars(importlib.import_module(f"{package}.{module}"))
            if name in namespace and not name.startswith("__"):
                return namespace[name]
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(modules) | set(forwarded))

    return __getattr__, __dir__

"""What a sweep worker of the paper's reproduction runs: `run_paper_spec`, which hands each run
spec to the run function of its study (no pandas, no matplotlib: tests/test_worker_imports.py's
rule, checked for this module in tests/test_reproduce_paper.py)."""

from __future__ import annotations

import importlib
from typing import Any, Callable

from mjcsd.studies.paper.config import RUN_FUNCTIONS, unwrap_spec
from mjcsd.sweep import RunSpec


def run_function_of(kind: str) -> Callable[[RunSpec], Any]:
    """The run function of a run kind (`RUN_FUNCTIONS`), imported on first use."""
    if kind not in RUN_FUNCTIONS:
        raise ValueError(f"unknown run kind {kind!r}; choose one of {', '.join(RUN_FUNCTIONS)}")
    module, name = RUN_FUNCTIONS[kind]
    return getattr(importlib.import_module(module), name)


def kind_of(run_function: Callable[[RunSpec], Any]) -> str:
    """The run kind whose run function is `run_function` (a study's ``run_function()``)."""
    for kind in RUN_FUNCTIONS:
        if run_function_of(kind) is run_function:
            return kind
    raise ValueError(f"no run kind runs {getattr(run_function, '__qualname__', run_function)!r}; "
                     f"the paper's sweep knows {', '.join(RUN_FUNCTIONS)}")


def run_paper_spec(spec: RunSpec) -> Any:
    """Run one spec of the paper's sweep: unwrap it and call its study's run function (module
    level, so process pools and Dask can pickle it).  Returns what that function returns."""
    kind, inner = unwrap_spec(spec)
    return run_function_of(kind)(inner)

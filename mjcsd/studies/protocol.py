"""The one shape every study has: its runs, what runs one, the table over the runs, the report.

A study is a frozen dataclass of typed options (never an ``args`` namespace) with

- ``specs()``: the `mjcsd.sweep.RunSpec` of every run (conditions x seeds, condition-major);
- ``run_function()``: the module-level function of one `RunSpec` that a sweep worker runs (it
  imports no pandas, no matplotlib: tests/test_worker_imports.py);
- ``table(runs)``: one row per condition from the sweep's frame of runs;
- ``report(table, runs)``: the Markdown that sets the table beside the paper.

`mjcsd.sweep.run_sweep(study.run_function(), study.specs(), store)` then gives the runs.  The
cart-pole (`mjcsd.studies.cartpole.study.CartPoleStudy`), LOE (`quadrotor.sweep.LoeSweep`), vibration
(`vibration.study.VibrationStudy`) and real-craft (`real_craft.study.RealCraftStudy`) studies
implement it; each study's ``run_study`` writes the files from these four.
"""

from __future__ import annotations

from typing import Any, Callable, Protocol, runtime_checkable

from mjcsd.sweep import RunSpec


@runtime_checkable
class Study(Protocol):
    def specs(self) -> list[RunSpec]:
        """Every run of the study."""

    def run_function(self) -> Callable[[RunSpec], Any]:
        """The picklable function that runs one spec."""

    def table(self, runs) -> Any:
        """One row per condition (a pandas DataFrame) from the sweep's runs."""

    def report(self, table, runs) -> str:
        """The study's Markdown report."""

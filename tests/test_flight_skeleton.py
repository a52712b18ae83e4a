"""The one loop skeleton of both chains (`mjcsd.flight.kernel`, "One loop") and its disk cache.

References: the code objects numba compiles (one template, compiled per chain, with the chain's
stages as its globals) and numba's own cache statistics in fresh processes on a copy of the
package (a stale cache entry after a change of a stage module would be a hit).
"""

from __future__ import annotations

import shutil
import textwrap
from pathlib import Path

from _package_copy import script_runner


def test_one_skeleton_and_the_cache_key_covers_the_stage_module(tmp_path):
    """Both chains' loops are the one skeleton compiled with their stages; a cached real-chain
    loop is recompiled when its stages' file changes (numba's cache checks only the skeleton's
    file: the closure's digest must cover `mjcsd.flight.real_craft`, `kernel.py` "Caching")."""
    from mjcsd.flight import kernel, real_craft

    paper, real_chain = kernel.run_flight.py_func.__code__, real_craft.run_real_craft_flight.py_func.__code__
    assert (paper.co_filename, paper.co_firstlineno) == (real_chain.co_filename, real_chain.co_firstlineno)
    assert paper.co_filename == kernel.__file__  # (the one skeleton, compiled per chain)
    assert paper.co_argcount + len(real_craft.CHAIN_INPUTS) - 1 == real_chain.co_argcount
    assert kernel.run_flight.py_func.__globals__["chain_substep"] is kernel._paper_substep
    assert real_craft.run_real_craft_flight.py_func.__globals__["chain_substep"] is real_craft._real_substep
    package = Path(__file__).resolve().parent.parent / "mjcsd"
    shutil.copytree(package, tmp_path / "mjcsd", ignore=shutil.ignore_patterns("__pycache__"))
    script = textwrap.dedent("""
        import json
        from mjcsd.flight import fly_compiled, real_craft
        from mjcsd.systems.indiflight import IndiflightProfile
        from mjcsd.tasks.quadrotor import FlightConfig
        fly_compiled(FlightConfig(trajectory="hover", duration_s=0.01), 0, chain=IndiflightProfile())
        stats = real_craft.run_real_craft_flight.stats
        print(json.dumps({"hits": sum(stats.cache_hits.values()), "misses": sum(stats.cache_misses.values())}))
    """)
    run = script_runner(tmp_path, script)

    assert run() == {"hits": 0, "misses": 1}  # compiled and cached
    assert run() == {"hits": 1, "misses": 0}  # from the cache
    stages = tmp_path / "mjcsd" / "flight" / "real_craft.py"
    stages.write_text(stages.read_text() + "\n# a change in the real chain's stages\n")
    assert run() == {"hits": 0, "misses": 1}  # recompiled: the cache key covers the stage module


def test_a_chain_with_too_many_inputs_is_refused():
    """A stage call of more than 30 arguments would be compiled as a call through a tuple
    (`kernel.MAX_CALL_ARGUMENTS`): the builder refuses such a chain."""
    import pytest

    from mjcsd.flight import kernel

    with pytest.raises(ValueError, match="at most 20 together"):
        kernel.build_flight_loop("too_wide", kernel.PAPER_STAGES, "", 12, 9)
    with pytest.raises(ValueError, match="stages are"):
        kernel.build_flight_loop("no_log", {k: v for k, v in kernel.PAPER_STAGES.items() if k != "chain_log"}, "", 1, 4)

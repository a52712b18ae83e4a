"""An episode's random streams from one seed: the plant's noise, the initial state, the faults, the sensor faults.

The noise stream is the seed's root generator, `numpy.random.default_rng(seed)` (so an env
episode reproduces the package's `run_episode(seed=seed)`); the others are children spawned from
the same `SeedSequence` (spawn keys 0, 1, 2), independent of it and of each other, so whatever a
policy does, and however many numbers one stream uses, the others are unchanged: a fault drawn
for a seed happens at the same time under every policy.  Episode k >= 1 after one seed uses the
sequence with spawn key (3, k), distinct from every stream above.
"""

from __future__ import annotations

import numpy as np

STREAMS = ("initial_state", "faults", "sensor")


def episode_sequence(entropy: int, episode: int) -> np.random.SeedSequence:
    """The root `SeedSequence` of episode `episode` (0: the seed itself) after a reset with `entropy`."""
    if episode == 0:
        return np.random.SeedSequence(entropy)
    return np.random.SeedSequence(entropy, spawn_key=(3, int(episode)))


def episode_streams(sequence: np.random.SeedSequence) -> dict[str, np.random.Generator]:
    """``{"noise": default_rng(sequence), "initial_state": ..., "faults": ..., "sensor": ...}``."""
    children = [np.random.SeedSequence(sequence.entropy, spawn_key=(*sequence.spawn_key, i))
                for i in range(len(STREAMS))]
    return {"noise": np.random.default_rng(sequence),
            **{name: np.random.default_rng(child) for name, child in zip(STREAMS, children)}}


def check_seed(seed) -> int | None:
    """A seed for `reset`: None or a non-negative integer (ValueError otherwise)."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or int(seed) < 0:
        raise ValueError(f"seed must be a non-negative integer or None, got {seed!r}")
    return int(seed)

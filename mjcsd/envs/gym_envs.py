"""Gymnasium environments over the package's plants: ``mjcsd/Quadrotor-v0`` and ``mjcsd/CartPole-v0``.

Both are thin: a `QuadrotorSimulation` / `CartPoleSimulation` does the episode; the env checks
the input, handles seeds and options, and renders.  Conventions:

- Actions are float32 in [-1, 1] (the mode's scale in the simulation's docstring).  An action
  outside the box is clipped to it (documented, as MuJoCo envs do); an action of the wrong shape
  or holding NaN or inf raises ValueError, with the episode left as it was.
- `reset(seed=s)` starts the streams of `mjcsd.envs.streams` from s; later resets without a seed
  continue from it (episode 1, 2, ...).  ``options={"faults": [...]}`` gives this episode's faults
  (specs or dicts, `mjcsd.envs.faults`), overriding the env's `faults` and `fault_sampler`; any
  other option is refused.  A bad seed, option or fault raises before anything is reset.
- `info` on reset and every step: ``"fault"`` (ground truth: active, kind, rotor, severity,
  onset_s, and every fault's record), ``"indicators"`` (AC1 and variance per channel, whether
  the window is full, the alarm), ``"cost"`` (1.0 on the step that loses control, the
  Safety-Gymnasium convention; else 0.0), ``"outcome"``.  The ground truth is in the observation
  only with ``privileged=True``.
- A loss of control (quadrotor) or an escape (cart-pole) terminates the episode, and so does a
  numerical divergence (outcome ``"diverged"``, cost 0: not a physical failure).  Truncation is
  the registered ``max_episode_steps`` (20 s and 10 s, the package's flight and episode lengths).
- ``render_mode="rgb_array"``: the scene from the package's camera, with ``indicator_panel=True``
  an AC1 strip beneath it.  ``metadata["render_fps"]`` is the control rate (one frame per step).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from mjcsd.envs.cartpole import CartPoleSimulation
from mjcsd.envs.kernels import clip_unit
from mjcsd.envs.quadrotor import QuadrotorSimulation
from mjcsd.envs.streams import check_seed, episode_sequence, episode_streams
from mjcsd.maths._jit import NUMBA_AVAILABLE

RESET_OPTIONS = ("faults",)
PANEL_COLOURS = np.array([[230, 80, 60], [60, 160, 230], [240, 190, 40], [120, 200, 90]], dtype=np.uint8)


class _PlantEnv(gym.Env):
    """What both envs share: input checks, seeding, options, rendering."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 0}
    _camera = None

    def _setup(self, simulation, render_mode: str | None, width: int, height: int, indicator_panel: bool) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        for name, value in (("width", width), ("height", height)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 16 <= value <= 4096:
                raise ValueError(f"render {name} must be a whole number of pixels in 16..4096, got {value!r}")
        self.simulation = simulation
        self.render_mode = render_mode
        self.width, self.height = int(width), int(height)
        self.indicator_panel = bool(indicator_panel)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(simulation.action_size,), dtype=np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(simulation.observation_size,), dtype=np.float32)
        self._entropy: int | None = None
        self._episode = 0
        self._renderer = None
        self._renderer_model = None
        self._panel_history: list[np.ndarray] = []

    @property
    def dt(self) -> float:
        return self.simulation.control_dt

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        seed = check_seed(seed)
        options = dict(options or {})
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise ValueError(f"unknown reset option(s) {', '.join(map(repr, unknown))}; known: {', '.join(RESET_OPTIONS)}")
        # Everything that can fail is done before the env changes (nothing is left half-reset).
        entropy = seed if seed is not None else self._entropy
        if entropy is None:
            entropy = int(np.random.SeedSequence().entropy)
        episode = 0 if seed is not None or self._entropy is None else self._episode
        streams = episode_streams(episode_sequence(entropy, episode))
        faults = self.simulation.prepare(options.get("faults"), streams["faults"])
        super().reset(seed=seed)
        self._entropy, self._episode = entropy, episode + 1
        self.simulation.reset(streams, faults)
        self._panel_history = []
        return self.simulation.observation(), self.simulation.info()

    def step(self, action):
        shape = self.action_space.shape
        if type(action) is np.ndarray and action.shape == shape and action.dtype in (np.float32, np.float64):
            values = action.astype(np.float64)  # (a copy: the caller's array is never touched)
        else:
            try:
                values = np.array(action, dtype=np.float64)  # (a copy, as above)
            except (TypeError, ValueError):
                raise ValueError(f"action must be {shape[0]} numbers, got {action!r}") from None
            if values.size != shape[0]:
                raise ValueError(f"action must have shape {shape}, got {values.shape}")
            values = values.reshape(shape)
        simulation = self.simulation
        if NUMBA_AVAILABLE:  # the check and the clipping (in place: `values` is the env's own copy) in one call
            if not clip_unit(values):
                raise ValueError(f"action holds NaN or inf: {values.tolist()}")
            simulation.step(values)
        else:
            # (A finite sum has finite terms; only a non-finite one needs the terms checked.)
            if not math.isfinite(sum(values.tolist())) and not np.all(np.isfinite(values)):
                raise ValueError(f"action holds NaN or inf: {values.tolist()}")
            np.maximum(values, -1.0, out=values)
            simulation.step(np.minimum(values, 1.0, out=values))
        if self.render_mode is not None and self.indicator_panel:
            self._panel_history.append(simulation.indicators.ac1)
        return simulation.observation(), simulation.reward(), simulation.terminated, False, simulation.info()

    # ------------------------------------------------------------------ rendering

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() without render_mode: make the env with render_mode='rgb_array'")
            return None
        if getattr(self.simulation, "plant", None) is None:
            raise RuntimeError("reset the environment before rendering it")
        import mujoco

        plant = self.simulation.plant
        panel_height = self.height // 4 if self.indicator_panel else 0
        if self._renderer is None or self._renderer_model is not plant.model:
            if self._renderer is not None:
                self._renderer.close()
            from mjcsd._gl import require_rendering

            require_rendering()
            self._renderer = mujoco.Renderer(plant.model, self.height - panel_height, self.width)
            self._renderer_model = plant.model
        self._renderer.update_scene(plant.data, camera=self._camera)
        frame = self._renderer.render()
        if not self.indicator_panel:
            return frame
        return np.concatenate([frame, self._panel(panel_height)], axis=0)

    def _panel(self, height: int) -> np.ndarray:
        """AC1 of each channel over the last `width` steps, y from -0.5 (bottom) to 1 (top); the
        alarm threshold as a grey line, a red bar on top once the alarm has fired."""
        panel = np.full((height, self.width, 3), 24, dtype=np.uint8)
        low, high = -0.5, 1.0
        indicators = self.simulation.indicators
        if indicators.rule is not None and low <= indicators.rule.threshold <= high:
            panel[int(round((high - indicators.rule.threshold) / (high - low) * (height - 1)))] = 90
        if indicators.alarm_time_s is not None:
            panel[:max(2, height // 20)] = (220, 40, 40)
        history = self._panel_history[-self.width:]
        if not history:
            return panel
        values = np.array(history)
        rows = np.round((high - np.clip(values, low, high)) / (high - low) * (height - 1))
        columns = np.arange(len(history)) + (self.width - len(history))
        for channel in range(values.shape[1]):
            finite = np.isfinite(rows[:, channel])
            panel[rows[finite, channel].astype(int), columns[finite]] = PANEL_COLOURS[channel % len(PANEL_COLOURS)]
        return panel

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()


class QuadrotorEnv(_PlantEnv):
    """``mjcsd/Quadrotor-v0``: the 3-inch quadrotor under the package's INDI (`QuadrotorSimulation`).

    Keyword arguments: ``control_mode`` ("motors", "rates", "position"), ``trajectory``
    ("hover", "lemniscate", "spiral"), ``faults``, ``fault_sampler``, ``privileged``, ``alarm``
    (an `AlarmRule` or None), ``render_mode``, ``width``, ``height``, ``indicator_panel`` and the
    simulation's options (``esc_telemetry``, ``allocation``, ``reference_offset_m``,
    ``max_rates_rad_s``, ``initial_position_noise_m``, ``trajectory_options``, ``omega_max``: the top
    rotor speed, rad/s, as the flight scripts' ``--omega-max``; ``controller``: None (default:
    "compiled" where the step is compiled and bit-equal), "python" or "compiled", the position
    mode's INDI).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": int(round(1.0 / QuadrotorSimulation.control_dt))}
    _camera = "chase"

    def __init__(self, control_mode: str = "position", trajectory: str = "hover", *, render_mode: str | None = None,
                 width: int = 480, height: int = 480, indicator_panel: bool = False, **options) -> None:
        self._setup(QuadrotorSimulation(trajectory, control_mode=control_mode, **options),
                    render_mode, width, height, indicator_panel)


class CartPoleEnv(_PlantEnv):
    """``mjcsd/CartPole-v0``: the paper's cart-pole under its NMPC (`CartPoleSimulation`).

    Keyword arguments: ``control_mode`` ("force", "nmpc_residual"), ``faults``,
    ``fault_sampler``, ``privileged``, ``alarm``, ``render_mode``, ``width``, ``height``,
    ``indicator_panel`` and the simulation's options (``parameters``, ``noise``,
    ``initial_state``, ``initial_state_noise``, ``max_force_n``, ``max_residual_n``).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": int(round(1.0 / CartPoleSimulation.control_dt))}
    _camera = "fixed"

    def __init__(self, control_mode: str = "nmpc_residual", *, render_mode: str | None = None,
                 width: int = 480, height: int = 480, indicator_panel: bool = False, **options) -> None:
        self._setup(CartPoleSimulation(control_mode=control_mode, **options), render_mode, width, height,
                    indicator_panel)


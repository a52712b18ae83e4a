"""The MuJoCo scene of a video frame: the model posed from a record's ``qpos`` at each frame's
time (`render_frames`), drawn offscreen through the backend `mjcsd._gl` chose (EGL, else
OSMesa, never a window), with decorations added as user geoms and colour overrides on a copy of
the model (`SceneDecorations`: reference path, the path flown so far, a damaged rotor's colour,
rotor discs whose opacity follows the logged rotor speeds) and cameras defined in code
(`OrbitCamera`).  Speed settings (no shadows, reflections or multisampling) follow from
`fast_visual`; see `benchmarks/bench_render.py`.

The quadrotor's propellers are translucent discs in its MJCF, which is what a spinning propeller
looks like on camera; nothing spins them, so there is no stroboscopic aliasing at 30 frames/s.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from typing import Iterator, Mapping, Sequence

import numpy as np

from mjcsd import _gl
from mjcsd._gl import RenderUnavailable
from mjcsd.render.panels import step_at

__all__ = ["OrbitCamera", "SceneDecorations", "check_scene", "effectiveness_rgba", "fast_visual", "render_frames"]


def _check_size(size) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in size)
    except (TypeError, ValueError):
        raise ValueError(f"size must be (width, height) in pixels, got {size!r}") from None
    if width < 16 or height < 16:
        raise ValueError(f"size must be at least 16x16 px, got {width}x{height}")
    return width, height



def effectiveness_rgba(effectiveness: float, healthy=(0.85, 0.85, 0.9, 0.55)) -> np.ndarray:
    """Colour of a rotor's propeller disc for thrust effectiveness lambda in [0, 1].

    Healthy (lambda = 1) keeps the model's colour; a loss of effectiveness 1 - lambda blends
    linearly to opaque red at a total loss, so the damaged rotor is plain to see.
    """
    if not (math.isfinite(effectiveness) and 0.0 <= effectiveness <= 1.0):
        raise ValueError(f"effectiveness must be in [0, 1], got {effectiveness!r}")
    loss = 1.0 - effectiveness
    red = np.array([0.95, 0.1, 0.05, 0.95])
    return (1.0 - loss) * np.asarray(healthy, dtype=float) + loss * red if loss > 0 else np.asarray(healthy, float)


@dataclasses.dataclass
class SceneDecorations:
    """What is drawn into the scene besides the model.

    `reference_path`: (n, 3) points in MuJoCo world coordinates [m], drawn whole as a line.
    `trail`: (steps, 3) positions [m] aligned with the record's steps, drawn up to the frame's time.
    `geom_rgba`: colour overrides by geom name (RGBA in [0, 1]), e.g. a damaged rotor's disc.
    `marker_body`: a body ringed by a translucent sphere of `marker_radius` [m], so that a small
    robot stays visible in a wide shot (a 3-inch quadrotor is a few pixels at 10 m).
    `rotor_geoms` with `rotor_speeds` ((steps, len(rotor_geoms)) [rad/s], aligned with the
    record's steps): each disc's opacity follows its rotor's speed, from `rotor_opacity[0]` at
    `rotor_speed_range[0]` to `rotor_opacity[1]` at `rotor_speed_range[1]` (a stopped propeller
    is all but invisible, a fast one a dense disc), its colour kept.
    """

    reference_path: np.ndarray | None = None
    trail: np.ndarray | None = None
    geom_rgba: Mapping[str, Sequence[float]] = dataclasses.field(default_factory=dict)
    reference_rgba: tuple[float, float, float, float] = (1.0, 0.85, 0.2, 0.9)
    trail_rgba: tuple[float, float, float, float] = (0.2, 0.85, 1.0, 0.9)
    marker_body: str | None = None
    marker_radius: float = 0.3  # [m]
    marker_rgba: tuple[float, float, float, float] = (1.0, 0.35, 0.2, 0.3)
    line_width: float = 2.0  # [px]
    max_segments: int = 120  # each polyline is thinned to about this many segments (each costs ~15 us)
    rotor_geoms: Sequence[str] = ()
    rotor_speeds: np.ndarray | None = None  # [rad/s] (steps, rotors)
    rotor_speed_range: tuple[float, float] = (0.0, 2500.0)  # [rad/s] speeds of the faintest and densest disc
    rotor_opacity: tuple[float, float] = (0.08, 0.8)


def fast_visual(model, width: int, height: int):
    """A copy of `model` set up for fast offscreen frames of `width` x `height`.

    No multisampling, no shadow map, the offscreen buffer just large enough: on Mesa's software
    rasteriser these are what cost (see `benchmarks/bench_render.py`).
    """
    model = copy.copy(model)
    model.vis.global_.offwidth = max(int(width), 1)
    model.vis.global_.offheight = max(int(height), 1)
    model.vis.quality.offsamples = 0
    model.vis.quality.shadowsize = 0
    return model


def _apply_geom_colours(model, geom_rgba: Mapping[str, Sequence[float]]) -> None:
    import mujoco

    for name, rgba in geom_rgba.items():
        geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        if geom < 0:
            raise ValueError(f"no geom named {name!r} in the model")
        rgba = np.asarray(rgba, dtype=float)
        if rgba.shape != (4,):
            raise ValueError(f"colour of {name!r} must be RGBA (4 numbers), got {rgba.tolist()}")
        model.geom_rgba[geom] = rgba
        model.geom_matid[geom] = -1  # a material's colour would win over geom_rgba


def _thin(points: np.ndarray, count: int) -> np.ndarray:
    if len(points) <= count + 1:
        return points
    keep = np.unique(np.linspace(0, len(points) - 1, count + 1).round().astype(int))
    return points[keep]


def _add_polyline(scene, points: np.ndarray, rgba, width: float) -> None:
    import mujoco

    points = np.asarray(points, dtype=float)
    points = points[np.all(np.isfinite(points), axis=1)]
    for a, b in zip(points[:-1], points[1:]):
        if scene.ngeom >= scene.maxgeom:
            return
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                            np.asarray(rgba, dtype=np.float32))
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, width, a, b)
        scene.ngeom += 1


@dataclasses.dataclass(frozen=True)
class OrbitCamera:
    """A camera defined in code rather than in the MJCF: it looks at `lookat` [m, world] from
    `distance` [m], `azimuth` and `elevation` [deg] (MuJoCo's free-camera convention), or, with
    `track_body`, keeps that view of the named body as it moves.  Picklable, unlike MjvCamera."""

    lookat: tuple[float, float, float] = (0.0, 0.0, 0.0)
    distance: float = 10.0
    azimuth: float = 90.0
    elevation: float = -30.0
    track_body: str | None = None

    def to_mjv(self, model):
        import mujoco

        camera = mujoco.MjvCamera()
        camera.lookat[:] = self.lookat
        camera.distance, camera.azimuth, camera.elevation = self.distance, self.azimuth, self.elevation
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        if self.track_body is not None:
            body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, self.track_body)
            if body < 0:
                raise ValueError(f"no body named {self.track_body!r} to track")
            camera.type, camera.trackbodyid = mujoco.mjtCamera.mjCAMERA_TRACKING, body
        return camera


def _camera(model, camera):
    import mujoco

    if isinstance(camera, mujoco.MjvCamera):
        return camera
    if isinstance(camera, OrbitCamera):
        return camera.to_mjv(model)
    if isinstance(camera, str):
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
            names = [model.camera(i).name for i in range(model.ncam)]
            raise ValueError(f"no camera named {camera!r} in the model (it has {', '.join(names) or 'none'})")
    elif isinstance(camera, (int, np.integer)) and not -1 <= camera < model.ncam:
        raise ValueError(f"camera index {camera} out of range [-1, {model.ncam})")
    return camera


def render_frames(record, model, *, camera, times: Sequence[float], size: tuple[int, int],
                  decorations: SceneDecorations | None = None) -> Iterator[np.ndarray]:
    """Yield the scene (no panel) at each time in `times` as (height, width, 3) uint8 frames.

    Needs GL (raises `RenderUnavailable` otherwise) and renders in this process.
    """
    status = _gl.require_rendering()
    if not status.in_process:
        raise RenderUnavailable(f"frames cannot be rendered in this process ({status.reason}); "
                                "use render_episode, which renders in a child process")
    import mujoco

    width, height = _check_size(size)
    qpos = check_scene(record, model, camera=camera, decorations=decorations)
    decorations = decorations or SceneDecorations()
    model = fast_visual(model, width, height)
    _apply_geom_colours(model, decorations.geom_rgba)
    camera = _camera(model, camera)
    rotor_geoms, rotor_alpha = _rotor_opacity(model, record, decorations)
    data = mujoco.MjData(model)
    reference = None
    if decorations.reference_path is not None:
        reference = _thin(np.asarray(decorations.reference_path, dtype=float).reshape(-1, 3), decorations.max_segments)
    trail = None if decorations.trail is None else np.asarray(decorations.trail, dtype=float).reshape(-1, 3)
    # A fixed stride keeps the trail's vertices where they were as it grows (no shimmer).
    trail_stride = 1 if trail is None else max(1, math.ceil(len(trail) / max(decorations.max_segments, 1)))
    marker = -1
    if decorations.marker_body is not None:
        marker = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, decorations.marker_body)
        if marker < 0:
            raise ValueError(f"no body named {decorations.marker_body!r} in the model")
    with mujoco.Renderer(model, height=height, width=width) as renderer:
        flags = renderer.scene.flags
        for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION):
            flags[flag] = 0
        # A frame must depend on its time alone, never on the frames drawn before it, so that a
        # worker drawing every n-th frame draws the serial render's frames: the first image a
        # fresh GL context draws can differ from later draws of the same scene by a least
        # significant bit here and there (seen on Mesa's llvmpipe), so one is drawn and dropped;
        # and mjv_updateScene starts the GL camera from the previous frame's (a bit of round-off
        # differs), so it starts from the new scene's every time.
        fresh_camera = [_gl_camera(renderer.scene.camera[j]) for j in range(2)]
        if len(times):
            data.qpos[:] = qpos[int(step_at(record, times[0]))]
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera)
            renderer.render()
        for t in times:
            k = int(step_at(record, t))
            data.qpos[:] = qpos[k]
            mujoco.mj_forward(model, data)
            for j, fields in enumerate(fresh_camera):
                for name, value in fields.items():
                    setattr(renderer.scene.camera[j], name, value)
            if rotor_alpha is not None:
                model.geom_rgba[rotor_geoms, 3] = rotor_alpha[k]
            renderer.update_scene(data, camera)
            if reference is not None:
                _add_polyline(renderer.scene, reference, decorations.reference_rgba, decorations.line_width)
            if trail is not None:
                shown = trail[: min(k, len(trail) - 1) + 1]
                _add_polyline(renderer.scene, np.concatenate([shown[::trail_stride], shown[-1:]]),
                              decorations.trail_rgba, decorations.line_width)
            if marker >= 0 and renderer.scene.ngeom < renderer.scene.maxgeom:
                mujoco.mjv_initGeom(renderer.scene.geoms[renderer.scene.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE,
                                    np.full(3, decorations.marker_radius), data.xpos[marker], np.eye(3).ravel(),
                                    np.asarray(decorations.marker_rgba, dtype=np.float32))
                renderer.scene.ngeom += 1
            yield renderer.render()




_GL_CAMERA_FIELDS = ("pos", "forward", "up", "frustum_center", "frustum_width", "frustum_bottom", "frustum_top",
                     "frustum_near", "frustum_far", "orthographic")


def _gl_camera(camera) -> dict:
    return {name: copy.copy(getattr(camera, name)) for name in _GL_CAMERA_FIELDS}


def check_scene(record, model, *, camera, decorations: SceneDecorations | None = None) -> np.ndarray:
    """Check, without GL, that `record` can be replayed on `model` from `camera` with
    `decorations` (one-line ValueErrors, as `render_frames` would raise them); returns the qpos."""
    import mujoco

    if "qpos" not in record.log:
        raise ValueError("the record has no 'qpos' log: the plant's log_row must include MuJoCo's qpos")
    qpos = np.asarray(record.log["qpos"], dtype=float)
    if qpos.ndim != 2 or qpos.shape[1] != model.nq:
        raise ValueError(f"record qpos has shape {qpos.shape}, the model has nq={model.nq}")
    _camera(model, camera)
    decorations = decorations or SceneDecorations()
    for name in decorations.geom_rgba:
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name) < 0:
            raise ValueError(f"no geom named {name!r} in the model")
    if decorations.marker_body is not None and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY,
                                                                   decorations.marker_body) < 0:
        raise ValueError(f"no body named {decorations.marker_body!r} in the model")
    if isinstance(camera, OrbitCamera) and camera.track_body is not None:
        camera.to_mjv(model)
    _rotor_opacity(model, record, decorations, apply=False)
    return qpos


def _rotor_opacity(model, record, decorations: SceneDecorations, *, apply: bool = True):
    """(geom ids, (steps, rotors) opacity) of the discs whose opacity follows the rotor speeds, or (None, None)."""
    import mujoco

    if decorations.rotor_speeds is None or not decorations.rotor_geoms:
        return None, None
    speeds = np.asarray(decorations.rotor_speeds, dtype=float)
    names = list(decorations.rotor_geoms)
    if speeds.ndim != 2 or speeds.shape != (len(record.time), len(names)):
        raise ValueError(f"rotor_speeds must be (steps, rotors) = ({len(record.time)}, {len(names)}), got {speeds.shape}")
    low, high = (float(v) for v in decorations.rotor_speed_range)
    if not (math.isfinite(low) and math.isfinite(high) and high > low):
        raise ValueError(f"rotor_speed_range must be an increasing pair of speeds, got {decorations.rotor_speed_range!r}")
    geoms = []
    for name in names:
        geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        if geom < 0:
            raise ValueError(f"no geom named {name!r} in the model")
        if apply and model.geom_matid[geom] >= 0:  # the material's colour would win over geom_rgba
            model.geom_rgba[geom] = model.mat_rgba[model.geom_matid[geom]]
            model.geom_matid[geom] = -1
        geoms.append(geom)
    faint, dense = decorations.rotor_opacity
    level = np.clip((np.nan_to_num(speeds, nan=low) - low) / (high - low), 0.0, 1.0)
    return np.asarray(geoms), (faint + (dense - faint) * level).astype(np.float32)

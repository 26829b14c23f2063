"""Offscreen rendering of MuJoCo scenes to RGB frames and mp4 files (``dime sim``, ``teleop`` and ``replay``).

MuJoCo picks its OpenGL back end when ``mujoco`` is first imported, from ``MUJOCO_GL``; importing ``dime_cli``
selects EGL when ``MUJOCO_GL`` is unset and no display exists (``osmesa`` also works, set it yourself).

On a CPU (Mesa's llvmpipe) the frame cost is the shadow pass, the floor's reflection (a second scene pass) and
multisampling. Measured at 320x240 on this 2-core machine: all three 38 ms, no shadow 18 ms, no shadow and no
reflection 10 ms; 4x multisampling doubles what is left. Offscreen **videos** (teleop, record, replay and eval) are
rendered **flat** (``quality="flat"``: no shadow, no reflection, no multisampling); the interactive viewer keeps
the **full** look.

The learners' **robot images** keep the full look by default (:data:`ROBOT_IMAGE_QUALITY`), although at their
48 px the flat look costs 0.14-0.18x as much and ``smooth`` (flat with multisampling) 0.27-0.37x (``dime bench
learn``): VINN learned less from cheaper images. On the flip bundle re-rendered in each look (the same
transitions) and the same three BYOL seeds, 50 trials each (session 18): full 8 / 33 / 5 successes, flat 8 / 3 / 1,
smooth 16 on the seed where full had 33. The shadows and the anti-aliased edges carry what the encoder uses.
``dime record --robot-image-quality`` chooses the look, each episode names it (``robot_image_quality``), and an
image policy renders the look it was trained on (:data:`LEGACY_ROBOT_IMAGE_QUALITY` for episodes and policies
from before the field).

Videos are written with OpenCV's ``mp4v`` encoder (the only mp4 encoder in the headless OpenCV wheel), into a
temporary file that replaces the target only when the video is complete, so an interrupted run never leaves a
broken file where an earlier clip was.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from types import TracebackType
from typing import Any, cast

import cv2
import mujoco
import numpy as np

from dime_cli.errors import ConfigError, DimeError


def has_display() -> bool:
    """Whether an interactive window can be opened (an X11 or Wayland display is set)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def camera_names(model: mujoco.MjModel) -> list[str]:
    """Names of the model's cameras."""
    return [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) or f"#{i}" for i in range(model.ncam)]


def check_video_path(path: str | Path) -> Path:
    """The path of an mp4 to write, checked before any work is done (an .mp4 name; its folder is created)."""
    from dime_cli.outputs import output_file

    path = Path(path)
    if path.suffix.lower() != ".mp4":
        raise DimeError(f"{path}: the video file must end in .mp4")
    return output_file(path)


_LOOKS = {"full": (True, True), "smooth": (False, True), "flat": (False, False)}
"""Each render look: (shadows and the floor's reflection, the model's multisampling)."""

RENDER_QUALITIES = tuple(_LOOKS)
"""``full``: shadows, reflections and the model's multisampling; ``smooth``: multisampling only; ``flat``: none of
them (7x cheaper than full on a CPU)."""

ROBOT_IMAGE_QUALITY = "full"
"""The default look of the robot images recorded with demonstrations (and so rendered for the image policies)."""

LEGACY_ROBOT_IMAGE_QUALITY = "full"
"""The look of robot images in episodes (and image policies trained on them) that do not name theirs: the look
every robot image had before ``robot_image_quality`` was recorded."""


def check_quality(quality: str, field: str = "quality") -> str:
    """``quality`` if it is one of :data:`RENDER_QUALITIES`; else a ConfigError naming ``field``."""
    if quality not in RENDER_QUALITIES:
        raise ConfigError(f"{field}: expected one of {', '.join(RENDER_QUALITIES)}, got '{quality}'")
    return quality


def draw_label(image: np.ndarray, text: str, corner: str = "top-left") -> np.ndarray:
    """Write ``text`` on ``image`` (RGB, in place) so that it reads on any background: white on a dark box.

    The font scales with the image (0.5 at 320 px wide); ``corner`` is top-left, top-right, bottom-left or
    bottom-right. Returns the image.
    """
    if not text:
        return image
    h, w = image.shape[:2]
    scale = max(0.4, w / 640)
    thick = max(1, round(scale * 1.5))
    (tw, th), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, thick)
    pad = max(3, round(4 * scale))
    x = pad if corner.endswith("left") else max(0, w - tw - 3 * pad)
    y = pad if corner.startswith("top") else max(0, h - th - base - 3 * pad)
    x1, y1 = min(w, x + tw + 2 * pad), min(h, y + th + base + 2 * pad)
    box = image[y:y1, x:x1]
    box[:] = (box * 0.35).astype(np.uint8)  # darken, keeping a hint of what is under it
    cv2.putText(
        image, text, (x + pad, y + pad + th), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), thick, cv2.LINE_AA
    )
    return image


class Renderer:
    """Renders a model's named camera offscreen to (height, width, 3) uint8 RGB frames."""

    def __init__(
        self, model: mujoco.MjModel, width: int = 640, height: int = 480, camera: str = "side", quality: str = "full"
    ) -> None:
        if width < 16 or height < 16:
            raise DimeError(f"render size must be at least 16x16 pixels, got {width}x{height}")
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
            raise DimeError(f"the scene has no camera '{camera}' (cameras: {', '.join(camera_names(model))})")
        self._shadows, multisampled = _LOOKS[check_quality(quality)]
        # The offscreen buffer must hold the frame; growing it on the compiled model is allowed.
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        samples = model.vis.quality.offsamples
        if not multisampled:  # read when the context is made: no multisampled buffer for this renderer
            model.vis.quality.offsamples = 0
        try:
            self._renderer = mujoco.Renderer(model, height=height, width=width)
        except Exception as exc:  # no GL context: wrong MUJOCO_GL, no EGL/OSMesa library
            backend = os.environ.get("MUJOCO_GL", "glfw (default)")
            raise DimeError(
                f"cannot render offscreen with MUJOCO_GL={backend} ({str(exc).splitlines()[0]}); "
                "set MUJOCO_GL=egl (or osmesa) before starting"
            ) from None
        finally:
            model.vis.quality.offsamples = samples
        self.camera, self.width, self.height, self.quality = camera, width, height, quality

    def render(self, data: mujoco.MjData, decorate: Callable[[mujoco.MjvScene], None] | None = None) -> np.ndarray:
        """One RGB frame of the scene in ``data`` from this renderer's camera; ``decorate`` may add geoms first."""
        self.update(data, decorate)
        return self.draw()

    def update(self, data: mujoco.MjData, decorate: Callable[[mujoco.MjvScene], None] | None = None) -> None:
        """Copy the scene out of ``data`` (fast; hold the simulation's lock for this part only)."""
        self._renderer.update_scene(data, camera=self.camera)
        if not self._shadows:
            flags = self._renderer.scene.flags
            flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
            flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        if decorate is not None:
            decorate(self._renderer.scene)

    def draw(self) -> np.ndarray:
        """Rasterize the scene copied by the last :meth:`update` (slow on a CPU; needs no lock)."""
        return self._renderer.render()

    def close(self) -> None:
        """Free the GL context."""
        self._renderer.close()

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self.close()


class VideoWriter:
    """Writes RGB frames of one size to an mp4 file (OpenCV ``mp4v``); the file appears complete on close."""

    def __init__(self, path: str | Path, fps: float, size: tuple[int, int]) -> None:
        self.path = check_video_path(path)
        if fps <= 0:
            raise DimeError(f"video frame rate must be > 0, got {fps}")
        self.fps, self.size = float(fps), (int(size[0]), int(size[1]))
        self._tmp = self.path.with_name(f".{self.path.stem}.partial.mp4")
        self._writer = cv2.VideoWriter(str(self._tmp), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, self.size)
        if not self._writer.isOpened():
            raise DimeError(f"{self.path}: OpenCV cannot write an mp4v video here")
        self.frames = 0

    def write(self, frame: np.ndarray) -> None:
        """Append one (height, width, 3) uint8 RGB frame."""
        w, h = self.size
        if frame.shape != (h, w, 3):
            raise ValueError(f"frame must be {h}x{w}x3 RGB, got shape {frame.shape}")
        self._writer.write(cv2.cvtColor(np.ascontiguousarray(frame), cv2.COLOR_RGB2BGR))
        self.frames += 1

    def close(self) -> Path:
        """Finish the file and move it into place; returns its path."""
        if self._writer is not None:
            self._writer.release()
            self._writer = None
            os.replace(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        """Drop the unfinished file, leaving whatever was at the path before untouched."""
        if self._writer is not None:
            self._writer.release()
            self._writer = None
            self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        if kind is None:
            self.close()
        else:
            self.abort()


_END = object()


class SceneVideo:
    """Renders snapshots of a scene and writes them to an mp4 on a thread of its own.

    :meth:`add` copies the state (``qpos``, mocap) and hands it to the thread; the thread owns the GL context, sets
    its own ``MjData`` to the state, renders at ``quality="flat"``, lets ``compose(rgb, payload)`` build the frame
    (e.g. the camera image beside the robot) and encodes it. MuJoCo's renderer and OpenCV release the interpreter
    lock, so on a 2-core machine the video costs the loop only the copy. The queue is bounded: when the thread
    falls behind, :meth:`add` waits, so every frame is written.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        path: str | Path,
        fps: float,
        size: tuple[int, int],
        *,
        camera: str = "side",
        frame_size: tuple[int, int] | None = None,
        compose: Callable[[np.ndarray, object], np.ndarray] | None = None,
        depth: int = 4,
    ) -> None:
        import queue
        import threading

        self.path = check_video_path(path)
        self.model, self.size, self.camera = model, size, camera
        self.compose = compose
        self._writer = VideoWriter(path, fps, frame_size or size)  # errors (bad path, fps) show here, at once
        self._queue: queue.Queue[object] = queue.Queue(maxsize=depth)
        self._error: BaseException | None = None
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, name="dime-video", daemon=True)
        self._thread.start()
        self._ready.wait()
        self._raise()

    @property
    def frames(self) -> int:
        return self._writer.frames

    def add(
        self, data: mujoco.MjData, spheres: tuple[np.ndarray, float, tuple[float, ...]] | None = None, payload=None
    ) -> None:
        """Queue one frame of the scene in ``data`` (copied now), with decorative spheres (points, radius, rgba)
        and the ``compose`` payload."""
        self._raise()
        state = (data.qpos.copy(), data.mocap_pos.copy(), data.mocap_quat.copy())
        self._queue.put((state, spheres, payload))

    def _run(self) -> None:
        try:
            renderer = Renderer(self.model, *self.size, camera=self.camera, quality="flat")
        except BaseException as exc:
            self._error = exc
            self._ready.set()
            return
        self._ready.set()
        data = mujoco.MjData(self.model)
        try:
            while (item := self._queue.get()) is not _END:
                state, spheres, payload = cast(tuple[tuple[np.ndarray, ...], Any, object], item)
                qpos, mocap_pos, mocap_quat = state
                data.qpos[:], data.mocap_pos[:], data.mocap_quat[:] = qpos, mocap_pos, mocap_quat
                mujoco.mj_kinematics(self.model, data)
                mujoco.mj_camlight(self.model, data)

                def decorate(scene: mujoco.MjvScene, spheres=spheres) -> None:
                    if spheres is not None:
                        add_spheres(scene, *spheres)

                rgb = renderer.render(data, decorate)
                self._writer.write(self.compose(rgb, payload) if self.compose else rgb)
        except BaseException as exc:
            self._error = exc
            while self._queue.get() is not _END:  # unblock the producer until it closes
                pass
        finally:
            renderer.close()

    def _raise(self) -> None:
        if self._error is not None:
            error, self._error = self._error, None
            raise error

    def close(self, ok: bool = True) -> Path | None:
        """Wait for the queued frames; the finished file's path (``ok``), or drop it."""
        if self._thread.is_alive():
            self._queue.put(_END)
            self._thread.join()
        if ok and self._error is None:
            return self._writer.close()
        self._writer.abort()
        self._raise()
        return None


def add_spheres(scene: mujoco.MjvScene, points: np.ndarray, radius: float, rgba: tuple[float, ...]) -> None:
    """Append decorative spheres to an mjvScene (targets, skeleton joints); non-finite points are skipped."""
    for p in np.asarray(points, dtype=float).reshape(-1, 3):
        if scene.ngeom >= scene.maxgeom:
            return
        if not np.all(np.isfinite(p)):
            continue
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(
            g,
            mujoco.mjtGeom.mjGEOM_SPHERE,
            np.array([radius, 0, 0]),
            p,
            np.eye(3).ravel(),
            np.asarray(rgba, np.float32),
        )
        scene.ngeom += 1

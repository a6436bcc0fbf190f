"""Pictures of a run from its ``log.npz``: the paper's Fig. 10 snapshots and an animation.

Nothing is simulated again. The station's own MultibodyPlant + SceneGraph
(``station.make_station``: the generated URDF's visual primitives, the blue cube), a floor and
the cameras make a render-only diagram, whose plant context is posed at each logged
state (joint angles ``q``, the cube's ``p_obj`` and ``quat_obj``) and Drake's VTK renderer
draws it through one ``RgbdSensor`` per scenario camera (``Scenario.cameras``, Drake's
``CameraConfig``; ``CameraConfig.MakeCameras()`` gives the color camera, without the LCM
publishing of ``ApplyCameraConfig``). The desired circle and the object's path are 3-D points
projected through the same camera's intrinsics and pose onto the images.

``render_run(run_dir)`` writes ``snapshots.png`` (one row per camera, one column per time)
and, with ``gif=True``, ``animation.gif`` at real-time speed.
"""

from __future__ import annotations

import dataclasses as dc
import os
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont
from pydrake.common.yaml import yaml_load_typed
from pydrake.geometry import (
    Box,
    GeometryInstance,
    LightParameter,
    MakeRenderEngineVtk,
    PerceptionProperties,
    RenderEngineVtkParams,
    RenderLabel,
    Rgba,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import CameraConfig, RgbdSensor

from dualarm_drake.base import reading, results
from dualarm_drake.model.feasibility import load_scenario
from dualarm_drake.robot.kinematics import rotation_exp
from dualarm_drake.scenario.checks import check_yaml_types, validate_cameras
from dualarm_drake.scenario.loading import parse_yaml
from dualarm_drake.scenario.schema import Scenario, ScenarioError, StationConfig
from dualarm_drake.station.station import make_station

STRIP = "snapshots.png"
ANIMATION = "animation.gif"
FLOOR_RGBA = np.array([0.86, 0.86, 0.86, 1.0])
DESIRED_RGB = (0, 150, 60)
ACTUAL_RGB = (220, 20, 20)
N_SNAPSHOTS = 5
MAX_SNAPSHOTS = 20
"""The most ``--times`` a strip draws (one column each: 20 make a strip 13 000 pixels wide at
the default camera size)."""
MAX_FRAMES = 1000
"""The most frames an animation holds (log duration x ``--fps`` + 1; the paper's 10 s run at
10 per s is 101): every frame is kept in memory until the GIF is written."""
MAX_ANIMATION_PIXELS = 300_000_000
"""Frames x width x height of an animation: 0.9 GB of RGB frames in memory."""
RENDER_OVERRIDES = ("cameras",)
"""What ``dualarm render --scenario_text`` may change: the views. Anything else (the station's
bases, the cube, the law) would draw a scene that was never simulated."""


def station_lights() -> list[LightParameter]:
    """A dimmed headlight (VTK's default, alone, leaves a grazing floor dark) and a light
    from above the station, for ``renderer_class: RenderEngineVtk`` given by name."""
    return [
        LightParameter(type="directional", frame="camera", direction=[0, 0, 1], intensity=0.55),
        LightParameter(type="directional", frame="world", direction=[-0.3, 0.2, -1.0],
                       intensity=0.65, color=Rgba(1.0, 1.0, 1.0, 1.0)),
    ]


@dc.dataclass
class View:
    """One camera: its Drake sensor and what projects world points onto its image."""

    name: str
    sensor: RgbdSensor
    X_WC: RigidTransform
    """Pose of the color sensor frame C (+z out of the lens, +x right, +y down) in the world."""
    K: np.ndarray
    """3x3 intrinsic matrix of the color camera."""
    width: int
    height: int

    def project(self, p_W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (u right, v down; N x 2) and depth along +z (N) of world points;
        a point behind the camera has depth <= 0 and meaningless pixels."""
        p_C = self.X_WC.inverse().multiply(np.asarray(p_W, float).reshape(-1, 3).T)
        z = p_C[2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = (self.K[:2, :2] @ (p_C[:2] / z) + self.K[:2, 2:3]).T
        return uv, z


class StationRenderer:
    """The station as simulated (``station.make_station``: the same plant, its visuals, the
    cube) plus a floor and the cameras, for posing only; ``set_state`` then ``image(name)``.

    The cameras read the station's exported ``query_object``; the floor and the render
    engines are added to its SceneGraph before any context of it exists."""

    def __init__(self, station: StationConfig, cameras: dict[str, CameraConfig]) -> None:
        if not cameras:
            raise ScenarioError("cameras: no camera to render with")
        builder = DiagramBuilder()
        self.station = make_station(station)
        scene_graph = self.station.scene_graph
        query = builder.AddSystem(self.station.diagram).GetOutputPort("query_object")
        floor = PerceptionProperties()
        floor.AddProperty("phong", "diffuse", Rgba(*FLOOR_RGBA))
        floor.AddProperty("label", "id", RenderLabel.kDontCare)
        source = scene_graph.RegisterSource("render_floor")
        floor_id = scene_graph.RegisterAnchoredGeometry(source, GeometryInstance(
            RigidTransform([0, 0, -0.005]), Box(20.0, 20.0, 0.01), "floor"))
        scene_graph.AssignRole(source, floor_id, floor)
        self.views: dict[str, View] = {}
        for name, config in cameras.items():
            if not scene_graph.HasRenderer(config.renderer_name):
                params = config.renderer_class
                if not isinstance(params, RenderEngineVtkParams):  # "" or "RenderEngineVtk"
                    params = RenderEngineVtkParams(
                        default_clear_color=config.background.rgba[:3], lights=station_lights())
                scene_graph.AddRenderer(config.renderer_name, MakeRenderEngineVtk(params))
            color, depth = config.MakeCameras()
            X_WB = config.X_PB.GetDeterministicValue()
            sensor = builder.AddSystem(
                RgbdSensor(scene_graph.world_frame_id(), X_WB, color, depth))
            sensor.set_name(f"camera_{name}")
            builder.Connect(query, sensor.query_object_input_port())
            intrinsics = color.core().intrinsics()
            self.views[name] = View(
                name, sensor, X_WB @ color.core().sensor_pose_in_camera_body(),
                intrinsics.intrinsic_matrix(), intrinsics.width(), intrinsics.height())
        self.plant = self.station.plant
        self.cube = self.station.object_body
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self.plant_context = self.plant.GetMyMutableContextFromRoot(self.context)
        self.q_index = self.station.q_index

    def set_state(self, q: np.ndarray, p_obj: np.ndarray | None = None,
                  quat_obj: np.ndarray | None = None) -> None:
        """Pose the arms at the joint angles ``q`` (both arms') and the cube at ``p_obj`` with
        the unit quaternion ``quat_obj`` (w, x, y, z), both as logged."""
        positions = self.plant.GetPositions(self.plant_context)
        positions[self.q_index] = q
        if self.cube is not None and p_obj is not None:
            start = self.cube.floating_positions_start()
            quat = np.asarray(quat_obj, float)
            positions[start:start + 4] = quat / np.linalg.norm(quat)
            positions[start + 4:start + 7] = p_obj
        self.plant.SetPositions(self.plant_context, positions)

    def image(self, name: str) -> np.ndarray:
        """The color image (H x W x 3, uint8) of camera ``name`` at the current state."""
        sensor = self.views[name].sensor
        rgba = sensor.color_image_output_port().Eval(sensor.GetMyContextFromRoot(self.context))
        return np.array(rgba.data[:, :, :3], dtype=np.uint8)


# ---------------------------------------------------------------------- the logged run


@dc.dataclass
class Run:
    """A run folder's scenario, log and metrics."""

    folder: Path
    scenario: Scenario
    logs: dict[str, np.ndarray]
    metrics: dict

    def index(self, t: float) -> int:
        """The log sample nearest to time ``t``."""
        return int(np.argmin(np.abs(self.logs["t"] - t)))

    def state(self, k: int) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """(q, p_obj, quat_obj) of sample ``k``."""
        logs = self.logs
        if "p_obj" not in logs:
            return logs["q"][k], None, None
        if "quat_obj" in logs:
            quat = logs["quat_obj"][k]
        else:  # a log from before quat_obj was kept: rot_err = log(R_d R^T), R_d = I
            quat = RotationMatrix(rotation_exp(-logs["rot_err"][k])).ToQuaternion()
            quat = np.array([quat.w(), quat.x(), quat.y(), quat.z()])
        return logs["q"][k], logs["p_obj"][k], quat


LOG_COLUMNS = {"t": 0, "p_obj": 3, "quat_obj": 4, "rot_err": 3, "p_obj_d": 3}
"""The log arrays drawing reads, with their columns (0: one value a sample), besides ``q``
(one column per joint of the run's pair)."""


def _check_logs(logs: dict[str, np.ndarray], path: Path, n_q: int) -> None:
    """The arrays drawing reads are numeric, one row per sample of ``t`` (``q``: ``n_q``
    columns): one line naming the log and the array otherwise (a damaged or foreign
    log.npz)."""
    if len(logs.get("t", ())) == 0 or "q" not in logs:
        raise ScenarioError(f"{path}: no logged states to render")
    n = len(logs["t"])
    for key, cols in {"t": 0, "q": n_q, **LOG_COLUMNS}.items():
        if key not in logs:
            continue
        a = logs[key]
        shape = (n,) if cols == 0 else (n, cols)
        if a.shape != shape or not np.issubdtype(a.dtype, np.number):
            want = f"{n} numbers" if cols == 0 else f"{n} x {cols} numbers"
            raise reading.InputFileError(f"{path}: damaged log: {key} holds {a.dtype} of shape "
                                         f"{a.shape}, not {want} (one row per sample of t)")
    if not np.all(np.isfinite(logs["t"])):
        raise reading.InputFileError(f"{path}: damaged log: t holds non-finite times")


def _check_states(run: Run, indices: Sequence[int]) -> None:
    """The samples to draw have finite states (a diverged run's log holds NaN or inf from
    some time on): one line naming the log and that time otherwise."""
    def finite(k: int) -> bool:
        return all(np.all(np.isfinite(x)) for x in run.state(k) if x is not None)

    if not all(finite(k) for k in set(indices)):
        states = [run.logs[key] for key in ("q", "p_obj", "quat_obj") if key in run.logs]
        first = int(np.argmin(np.all([np.all(np.isfinite(a), axis=1) for a in states], axis=0)))
        t = float(run.logs["t"][first])
        raise ScenarioError(f"{run.folder / 'log.npz'}: the state at t = {t:.4g} s is not "
                            f"finite (the run diverged): nothing drawn (give --times before "
                            f"{t:.4g} s)")


def load_run(folder: str | Path, scenario_text: str = "{}") -> Run:
    """Read ``scenario.yaml``, ``log.npz`` and ``metrics.json`` of a run folder;
    ``scenario_text`` overrides fields of the run's scenario (e.g. its cameras).

    A damaged folder (a file missing, not a regular file, too big, not UTF-8, not YAML /
    JSON / an npz archive, a log without the arrays drawing needs) is one line naming the
    file (ScenarioError or ``reading.InputFileError``), before anything is drawn."""
    folder = Path(folder)
    for name in ("scenario.yaml", "log.npz"):
        if not os.path.lexists(folder / name):
            raise FileNotFoundError(f"{folder}: not a run folder (no {name})")
    scenario_path = folder / "scenario.yaml"
    text = reading.read_text_limited(scenario_path, reading.MAX_TEXT_BYTES, "scenario file")
    scenario = load_scenario(scenario_text=text, validate=False, text_label=str(scenario_path))
    if scenario_text.strip() not in ("", "{}"):
        overrides = parse_yaml(scenario_text, "--scenario_text")
        if not isinstance(overrides, dict | None):
            raise ScenarioError(f"--scenario_text: must be a mapping of keys, got a "
                                f"{type(overrides).__name__}")
        for key in overrides or {}:
            if key not in RENDER_OVERRIDES:
                raise ScenarioError(
                    f"--scenario_text: {key}: a render draws the run as it was simulated "
                    f"({scenario_path}); only {', '.join(RENDER_OVERRIDES)} may be changed "
                    "(to draw another scene, run it)")
        check_yaml_types(overrides or {}, "--scenario_text")
        try:
            scenario = yaml_load_typed(schema=Scenario, data=scenario_text, defaults=scenario)
        except Exception as err:  # Drake raises plain Runtime/Type/ValueErrors here
            raise ScenarioError(f"--scenario_text: {err}") from err

    validate_cameras(scenario, "--scenario_text" if scenario_text.strip() not in ("", "{}")
                     else str(scenario_path))
    log_path = folder / "log.npz"
    logs = reading.read_logs(log_path)
    _check_logs(logs, log_path,
                len(scenario.station.q_start_a) + len(scenario.station.q_start_b))
    metrics_path = folder / "metrics.json"
    metrics = {}
    if os.path.lexists(metrics_path):  # optional (a log copied alone); damaged is an error
        metrics = reading.read_json_limited(metrics_path, reading.MAX_TEXT_BYTES, "metrics file")
        if not isinstance(metrics, dict):
            raise reading.InputFileError(f"{metrics_path}: damaged metrics file: a JSON "
                                         f"{type(metrics).__name__}, not an object")
    return Run(folder, scenario, logs, metrics)


def parse_times(text: str | None, t_end: float) -> list[float]:
    """``--times 0,2.5,5`` -> times in [0, t_end]; None -> 5 evenly from 0 to the end."""
    if text is None:
        return [float(t) for t in np.linspace(0.0, t_end, N_SNAPSHOTS)]
    try:
        times = [float(x) for x in text.split(",") if x.strip()]
    except ValueError as err:
        raise ScenarioError(f"--times: expected numbers like 0,2.5,5, got {text!r}") from err
    if not times:
        raise ScenarioError("--times: give at least one time")
    if len(times) > MAX_SNAPSHOTS:
        raise ScenarioError(f"--times: at most {MAX_SNAPSHOTS} times (one column each), got "
                            f"{len(times)}")
    for t in times:
        if not (np.isfinite(t) and -1e-9 <= t <= t_end + 1e-9):
            raise ScenarioError(f"--times: t = {t:g} s is outside the log (0 to {t_end:g} s)")
    return times


# ---------------------------------------------------------------------- drawing


def _font(size: int) -> ImageFont.ImageFont:
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1 has only the fixed bitmap font
        return ImageFont.load_default()


def _polyline(draw: ImageDraw.ImageDraw, view: View, points: np.ndarray, rgb, width: int,
              max_points: int = 400) -> None:
    """Draw the 3-D ``points`` (N x 3) projected through ``view`` (in front of it only)."""
    if len(points) == 0:
        return
    step = max(1, len(points) // max_points)
    pts = np.concatenate([points[::step], points[-1:]])
    uv, z = view.project(pts)
    run: list[tuple[float, float]] = []
    for (u, v), depth in zip(uv, z, strict=True):
        if depth > 1e-3:
            run.append((float(u), float(v)))
        elif len(run) > 1:
            draw.line(run, fill=rgb, width=width, joint="curve")
            run = []
    if len(run) > 1:
        draw.line(run, fill=rgb, width=width, joint="curve")


def annotate(image: np.ndarray, view: View, run: Run, k: int, label: str) -> Image.Image:
    """The rendered ``image`` with the desired path (green), the object's path up to sample
    ``k`` (red, a dot at the object) and ``label`` drawn on it."""
    out = Image.fromarray(image)
    draw = ImageDraw.Draw(out)
    width = max(1, round(view.width / 200))
    logs = run.logs
    if "p_obj_d" in logs:
        _polyline(draw, view, logs["p_obj_d"], DESIRED_RGB, width)
    if "p_obj" in logs:
        _polyline(draw, view, logs["p_obj"][:k + 1], ACTUAL_RGB, width)
        ((u, v),), z = view.project(logs["p_obj"][k])
        if z[0] > 1e-3:
            r = 1.5 * width + 1
            draw.ellipse((u - r, v - r, u + r, v + r), fill=ACTUAL_RGB)
    draw.text((6, 4), label, fill=(0, 0, 0), font=_font(max(10, view.height // 18)))
    return out


def run_title(run: Run) -> str:
    """``MSMIC(tanh), circle: ...`` and, for a stopped run, where and why it stopped."""
    title = run.scenario.law.label
    kind = run.metrics.get("experiment", "")
    if kind:
        title += f", {kind}"
    if "p_obj_d" in run.logs:
        title += ": desired path (green), object path (red)"
    if run.metrics and not run.metrics.get("complete", True):
        title += f"; stopped: {run.metrics.get('stop_reason', '')}"
    return title


@dc.dataclass
class RenderReport:
    """What ``render_run`` wrote and how long the renderer took per image."""

    paths: list[Path]
    frames: int
    render_s_per_frame: float
    """Mean wall time of one Drake color image (the VTK render), overlays excluded."""
    render_cpu_s_per_frame: float
    """The same in CPU time of this process (less affected by a busy machine)."""
    setup_s: float
    """Building the render-only diagram and the first render (VTK start-up)."""


class _Timer:
    def __init__(self) -> None:
        self.total, self.cpu, self.count = 0.0, 0.0, 0

    def image(self, renderer: StationRenderer, name: str) -> np.ndarray:
        start, cpu = time.perf_counter(), time.process_time()
        out = renderer.image(name)
        self.total += time.perf_counter() - start
        self.cpu += time.process_time() - cpu
        self.count += 1
        return out


def _save_atomic(path: Path, save) -> None:
    """``save(file)`` into a temporary file renamed to ``path`` (``results.write_bytes_atomic``:
    a link at ``path`` is replaced, never written through)."""
    results.write_bytes_atomic(path, writer=save)


def snapshot_strip(run: Run, renderer: StationRenderer, times: Sequence[float],
                   timer: _Timer) -> Image.Image:
    """Fig. 10 style: one row per camera, one column per time, a title line on top."""
    rows = []
    for name, view in renderer.views.items():
        row = []
        for j, t in enumerate(times):
            k = run.index(t)
            renderer.set_state(*run.state(k))
            label = f"t = {run.logs['t'][k]:.3g} s" + (f"  ({name})" if j == 0 else "")
            row.append(annotate(timer.image(renderer, name), view, run, k, label))
        rows.append(row)
    gap = 4
    widths = [max(r[j].width for r in rows) for j in range(len(times))]
    heights = [max(p.height for p in r) for r in rows]
    font = _font(max(12, heights[0] // 16))
    title_h = int(font.size * 1.6) if hasattr(font, "size") else 20
    strip = Image.new("RGB", (sum(widths) + gap * (len(widths) - 1),
                              title_h + sum(heights) + gap * (len(heights) - 1)), "white")
    ImageDraw.Draw(strip).text((6, title_h * 0.2), run_title(run), fill=(0, 0, 0), font=font)
    y = title_h
    for row, h in zip(rows, heights, strict=True):
        x = 0
        for panel, w in zip(row, widths, strict=True):
            strip.paste(panel, (x, y))
            x += w + gap
        y += h + gap
    return strip


def animation_frames(run: Run, renderer: StationRenderer, camera: str, fps: int,
                     timer: _Timer) -> list[Image.Image]:
    """One frame every 1/fps s of simulated time, from 0 to the end of the log."""
    t_end = float(run.logs["t"][-1])
    frames = []
    for i in range(int(np.floor(t_end * fps + 1e-9)) + 1):
        k = run.index(i / fps)
        renderer.set_state(*run.state(k))
        frames.append(annotate(timer.image(renderer, camera), renderer.views[camera], run, k,
                               f"t = {run.logs['t'][k]:5.2f} s"))
    return frames


def render_run(folder: str | Path, times: str | Sequence[float] | None = None,
               gif: bool = False, strip: bool = True, fps: int = 10,
               camera: str | None = None, scenario_text: str = "{}",
               progress: bool = False) -> RenderReport:
    """Write ``snapshots.png`` (``strip``) and ``animation.gif`` (``gif``) into ``folder``.

    ``times``: ``"0,2.5,5"`` or a list (default: 5 from 0 to the end of the log).
    ``fps``: animation frames per simulated second, shown at real-time speed (GIF frame
    times are in 1/100 s, so ``fps`` must divide 100). ``camera``: the animation's camera
    (default: the first). Each file is written atomically, replacing an earlier render.
    """
    # Locked for the whole render: a command replacing the folder (``run --force``) cannot
    # swap it between what is read here and the pictures written into it.
    with results.folder_locked(folder):
        return _render_locked(folder, times, gif, strip, fps, camera, scenario_text, progress)


def _render_locked(folder, times, gif, strip, fps, camera, scenario_text,
                   progress) -> RenderReport:
    run = load_run(folder, scenario_text)
    t_end = float(run.logs["t"][-1])
    default = times is None
    times = parse_times(times, t_end) if default or isinstance(times, str) else [
        float(t) for t in times]
    if default:  # a log shorter than 5 samples: each sample once
        times = sorted({float(run.logs["t"][run.index(t)]) for t in times})
    if gif and (fps <= 0 or 100 % fps):
        raise ScenarioError(f"--fps: must divide 100 (GIF frame times are 1/100 s), got {fps}")
    camera = camera or next(iter(run.scenario.cameras))
    if camera not in run.scenario.cameras:
        raise ScenarioError(f"--camera: no camera '{camera}' (cameras: "
                            f"{', '.join(run.scenario.cameras)})")
    drawn = [run.index(t) for t in times] if strip else []
    if gif:
        n = int(np.floor(t_end * fps + 1e-9)) + 1
        cam = run.scenario.cameras[camera]
        if n > MAX_FRAMES or n * cam.width * cam.height > MAX_ANIMATION_PIXELS:
            raise ScenarioError(
                f"--gif: a {t_end:g} s log at --fps {fps} is {n} frames of {cam.width} x "
                f"{cam.height} pixels, at most {MAX_FRAMES} frames and "
                f"{MAX_ANIMATION_PIXELS:.3g} pixels in all (a lower --fps, or a smaller "
                f"cameras.{camera})")
        drawn += [run.index(i / fps) for i in range(n)]
    _check_states(run, drawn)
    # Only into a result folder dualarm wrote, never over a picture it did not write; the
    # pictures join its marker first (--force still replaces the folder). Before VTK starts.
    results.claim_names(folder, ([STRIP] if strip else []) + ([ANIMATION] if gif else []),
                        kind="run")
    start = time.perf_counter()
    renderer = StationRenderer(run.scenario.station, run.scenario.cameras)
    renderer.set_state(*run.state(0))
    renderer.image(camera)  # VTK start-up, kept out of the per-frame time
    setup = time.perf_counter() - start
    timer = _Timer()
    paths: list[Path] = []
    folder = Path(folder)
    if strip:
        image = snapshot_strip(run, renderer, times, timer)
        path = folder / STRIP
        _save_atomic(path, lambda p: image.save(p, format="PNG", optimize=True))
        paths.append(path)
    if gif:
        if progress:
            n = int(np.floor(t_end * fps + 1e-9)) + 1
            print(f"rendering {n} frames ({camera}, {fps} per s) ...", flush=True)
        frames = animation_frames(run, renderer, camera, fps, timer)
        path = folder / ANIMATION
        _save_atomic(path, lambda p: frames[0].save(
            p, format="GIF", save_all=True, append_images=frames[1:],
            duration=1000 // fps, loop=0))
        paths.append(path)
    n = max(timer.count, 1)
    return RenderReport(paths, timer.count, timer.total / n, timer.cpu / n, setup)

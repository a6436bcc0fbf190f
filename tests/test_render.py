"""Rendering a run from its log: the pictures show the logged state where the cameras say.

One short run (the circle sped up so the cube travels half round it in 1 s) is rendered at
small image sizes; the renderer's pixels are checked against the logged poses projected
through the camera model, the arms against the paper's D-H chain (not Drake's kinematics).
"""

from __future__ import annotations

import io as _io
import pickle

import numpy as np
import pytest
from PIL import Image
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RotationMatrix

from dualarm_drake.app.cli import main
from dualarm_drake.app.run import ProgressBar, run_to_folder, summary_lines
from dualarm_drake.model.feasibility import load_scenario
from dualarm_drake.report.render import StationRenderer, load_run, render_run
from dualarm_drake.robot import iiwa as P
from dualarm_drake.scenario.loading import dump_scenario
from tests.conftest import ROOT, load_script

W, H = 160, 120
SMALL = f"{{oblique: {{width: {W}, height: {H}}}, top: {{width: {W}, height: {H}}}}}"
FAST = f"{{duration: 1.0, trajectory: {{period: 2.0}}, cameras: {SMALL}}}"
SIDE = P.OBJECT_SIDE


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    scenario = load_scenario(ROOT / "diagrams/circle_transport.yaml", "msmic_tanh", FAST)
    out = tmp_path_factory.mktemp("render") / "fast"
    run_to_folder(scenario, out, progress=False, figures=False)
    return out


@pytest.fixture(scope="module")
def rendered(run_dir):
    run = load_run(run_dir)
    return run, StationRenderer(run.scenario.station, run.scenario.cameras)


def _cube_mask(img: np.ndarray) -> np.ndarray:
    r, g, b = (img[..., i].astype(int) for i in range(3))
    return (b > 100) & (b - np.maximum(r, g) > 60)


def _orange_mask(img: np.ndarray) -> np.ndarray:
    r, g, b = (img[..., i].astype(int) for i in range(3))
    return (r > 90) & (r - b > 60) & (g > 0.25 * r) & (g < 0.75 * r)


def _segment_distance(px: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    s = np.clip(((px - a) @ ab) / max(ab @ ab, 1e-12), 0.0, 1.0)
    return np.linalg.norm(px - (a + s[:, None] * ab), axis=1)


def _dh_points(q: np.ndarray, base) -> list[np.ndarray]:
    """D-H frame origins O_0 .. O_7 of one arm (the paper's Table 2, no Drake)."""
    T = np.eye(4)
    T[:3, 3] = base
    out = [T[:3, 3].copy()]
    for qi, row in zip(q, P.DH_TABLE, strict=True):
        Rz = np.eye(4)
        Rz[:3, :3] = P.rot_z(qi)
        T = T @ Rz @ P.dh_row_constant(*row)
        out.append(T[:3, 3].copy())
    return out


@pytest.mark.parametrize("camera", ["oblique", "top"])
def test_cube_pixels_are_where_the_logged_pose_projects(rendered, camera):
    run, renderer = rendered
    view = renderer.views[camera]
    ends = []
    for k in (0, len(run.logs["t"]) // 2, len(run.logs["t"]) - 1):
        q, p, quat = run.state(k)
        renderer.set_state(q, p, quat)
        mask = _cube_mask(renderer.image(camera))
        R = RotationMatrix(Quaternion(quat / np.linalg.norm(quat))).matrix()
        corners = np.array([p + R @ (0.5 * SIDE * np.array([sx, sy, sz]))
                            for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        uv, z = view.project(corners)
        assert np.all(z > 0)
        rows, cols = np.nonzero(mask)
        assert len(rows) > 50, "the cube is not in the picture"
        # The silhouette of a convex box is the hull of its projected corners: same extent.
        got = np.array([cols.min(), rows.min(), cols.max() + 1, rows.max() + 1])
        want = np.array([uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()])
        np.testing.assert_allclose(got, want, atol=3.0, err_msg=f"{camera}, sample {k}")
        ends.append(uv.mean(axis=0))
    # The cube went half round the circle (0.4 m): the pictures follow the log.
    assert np.linalg.norm(ends[-1] - ends[0]) > 10.0


@pytest.mark.parametrize("camera", ["oblique", "top"])
def test_arm_pixels_are_where_the_links_project(rendered, camera):
    run, renderer = rendered
    view = renderer.views[camera]
    f = view.K[0, 0]
    k = len(run.logs["t"]) - 1
    q, p, quat = run.state(k)
    renderer.set_state(q, p, quat)
    orange = _orange_mask(renderer.image(camera))
    sensor = view.sensor
    depth = np.asarray(sensor.depth_image_32F_output_port().Eval(
        sensor.GetMyContextFromRoot(renderer.context)).data)[..., 0]
    rows, cols = np.nonzero(orange)
    px = np.column_stack([cols, rows]) + 0.5
    assert len(px) > 200
    segments = []  # the orange cylinders: links 1, 3, 5 and most of link 7 (D-H offsets)
    gen = load_script("generate_iiwa14_model")
    short = (gen.SENSOR_LENGTH + gen.SENSOR_GAP) / P.DH_TABLE[6][0]  # link 7 ends at the sensor
    for base, qa in ((P.BASE_A, q[:7]), (P.BASE_B, q[7:])):
        origins = _dh_points(qa, base)
        for i in (1, 3, 5, 7):
            a, b = origins[i - 1], origins[i]
            segments.append((a, b if i < 7 else a + (1 - short) * (b - a), gen.LINK_RADII[i - 1]))
    near = np.full(len(px), np.inf)
    hits = []
    for a, b, radius in segments:
        uv, z = view.project(np.array([a, b]))
        reach = f * radius / z.min()
        near = np.minimum(near, _segment_distance(px, uv[0], uv[1]) - reach)
        if radius < 0.05:  # link 7: mostly inside the wrist sphere and the sensor disc
            continue
        for s in np.linspace(0.3, 0.7, 5):  # clear of the joint spheres at both ends
            point = a + s * (b - a)
            (c,), (zc,) = view.project(point)
            u, v = int(c[0]), int(c[1])
            ray = point - view.X_WC.translation()
            ray /= np.linalg.norm(ray)
            # The ray meets the cylinder r / sin(ray, axis) before its axis, at depth:
            sin = np.linalg.norm(np.cross(ray, (b - a) / np.linalg.norm(b - a)))
            front = zc - radius / max(sin, 1e-3) * (ray @ view.X_WC.rotation().col(2))
            if sin < 0.3 or not (0 <= u < W and 0 <= v < H) or depth[v, u] < front - 0.01:
                continue  # seen end-on, outside the picture, or something in front
            hits.append(np.min(np.linalg.norm(px - c, axis=1)) < 2.0)
    # Every orange pixel is on a projected link (within 2 px of its outline) ...
    assert np.max(near) < 2.0, f"orange pixels {np.max(near):.1f} px off the links"
    # ... and each visible link point is drawn in the link's colour.
    assert len(hits) >= 15 and np.mean(hits) == 1.0, (len(hits), np.mean(hits))


def test_strip_and_animation_have_the_expected_frames(run_dir):
    report = render_run(run_dir, times="0,0.5,1", gif=True, fps=20)
    strip, gif = report.paths
    assert strip.name == "snapshots.png" and gif.name == "animation.gif"
    with Image.open(strip) as im:
        assert im.width == 3 * W + 2 * 4  # three times side by side
        assert 2 * H + 4 < im.height < 2 * H + 4 + 40  # two cameras stacked, a title line
        panel = np.asarray(im.convert("RGB"))[-H:, -W:]  # top view at t = 1 s
    red = (panel[..., 0] > 180) & (panel[..., 1] < 80) & (panel[..., 2] < 80)
    assert red.sum() > 20, "the object's path is not drawn"
    with Image.open(gif) as im:
        assert im.n_frames == 21 and im.size == (W, H)  # 0, 0.05, ..., 1.0 s
        durations = []
        for i in range(im.n_frames):
            im.seek(i)
            durations.append(im.info["duration"])
    assert durations == [50] * 21  # 20 frames per simulated second, played in real time
    assert report.frames == 2 * 3 + 21 and report.render_s_per_frame > 0


def test_render_cli_and_its_bad_input(run_dir, tmp_path, capsys):
    assert main(["render", str(run_dir), "--times", "0,1"]) == 0
    assert "ms per image" in capsys.readouterr().out
    assert main(["render", str(run_dir), "--times", "0,5"]) == 2
    assert "--times: t = 5 s is outside the log" in capsys.readouterr().err
    assert main(["render", str(run_dir), "--gif", "--fps", "30"]) == 2
    assert "--fps" in capsys.readouterr().err
    assert main(["render", str(tmp_path)]) == 2
    assert "not a run folder" in capsys.readouterr().err
    bad = "{cameras: {top: {width: -4}}}"
    assert main(["render", str(run_dir), "--scenario_text", bad]) == 2
    assert "cameras.top: Invalid camera configuration: Width (-4)" in capsys.readouterr().err


def test_bad_cameras_are_refused_before_a_run(tmp_path, capsys):
    base = ["run", "--scenario_file", str(ROOT / "diagrams/circle_transport.yaml"),
            "--scenario_name", "msmic_tanh", "--output", str(tmp_path / "x")]
    for text, message in (
        ("{cameras: {top: {widht: 5}}}", "cameras.top.widht: unknown key"),
        ("{cameras: {top: {renderer_class: RenderEngineGl}}}",
         "cameras.top.renderer_class: must be RenderEngineVtk"),
        ("{cameras: {top: {X_PB: {base_frame: iiwa_a::iiwa_link_7}}}}",
         "cameras.top.X_PB.base_frame: cameras are placed in the world frame"),
        ("{cameras: {top: {height: tall}}}", "cameras.top.height: must be an integer"),
    ):
        assert main(base + ["--scenario_text", text]) == 2
        assert message in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_cameras_survive_yaml_and_pickle():
    text = ("{cameras: {side: {width: 64, height: 48, X_PB: {translation: [0, -3, 0.5], "
            "rotation: !Rpy {deg: [-90, 0, 0]}}}}}")
    s = load_scenario(scenario_text=text)
    assert set(s.cameras) == {"oblique", "top", "side"}  # merged into the defaults
    for again in (load_scenario(scenario_text=dump_scenario(s)), pickle.loads(pickle.dumps(s))):
        X = again.cameras["side"].X_PB.GetDeterministicValue()
        np.testing.assert_allclose(X.translation(), [0, -3, 0.5])
        np.testing.assert_allclose(X.rotation().matrix(),
                                   s.cameras["side"].X_PB.GetDeterministicValue()
                                   .rotation().matrix(), atol=1e-12)
        assert again.cameras["side"].width == 64


def test_run_writes_snapshots_unless_asked_not_to(tmp_path, capsys):
    base = ["run", "--scenario_file", str(ROOT / "diagrams/station.yaml"), "--scenario_name",
            "hold", "--scenario_text", f"{{duration: 0.05, cameras: {SMALL}}}"]
    assert main(base + ["--output", str(tmp_path / "a")]) == 0
    out = capsys.readouterr().out
    assert (tmp_path / "a" / "snapshots.png").exists()
    assert "complete" in out and out.rstrip().endswith(f"wrote {tmp_path / 'a'}")
    assert main(base + ["--output", str(tmp_path / "b"), "--no-render"]) == 0
    assert not (tmp_path / "b" / "snapshots.png").exists()


def test_a_folder_rendered_later_is_still_replaceable_with_force(tmp_path):
    """``dualarm render`` (and reproduce's strips) write into a finished, marked result: the
    pictures join its marker, so ``--force`` still replaces it and nothing else is added."""
    base = ["run", "--scenario_file", str(ROOT / "diagrams/station.yaml"), "--scenario_name",
            "hold", "--scenario_text", f"{{duration: 0.05, cameras: {SMALL}}}",
            "--output", str(tmp_path / "a"), "--no-render"]
    assert main(base) == 0
    assert main(["render", str(tmp_path / "a"), "--times", "0,0.05"]) == 0
    (tmp_path / "a" / "notes.txt").write_text("mine")  # something dualarm did not write
    assert main(base + ["--force"]) == 2
    (tmp_path / "a" / "notes.txt").unlink()
    assert main(base + ["--force"]) == 0
    assert not (tmp_path / "a" / "snapshots.png").exists()


def test_run_summary_tells_the_result(run_dir):
    import json

    metrics = json.loads((run_dir / "metrics.json").read_text())
    text = "\n".join(summary_lines(metrics, run_dir))
    assert "complete" in text and f"wrote {run_dir}" in text
    rms = metrics["pos_err_rms_m"] * 1e3
    assert f"RMS {rms:.3g} mm" in text and "internal force" in text
    assert f"torque step after {metrics['transient_s']:g} s" in text
    stopped = dict(metrics, complete=False, stop_reason="object_error: too far at t = 0.5 s")
    assert "STOPPED: object_error: too far" in summary_lines(stopped, run_dir)[0]


class _Stream(_io.StringIO):
    def __init__(self, tty: bool) -> None:
        super().__init__()
        self.tty = tty

    def isatty(self) -> bool:
        return self.tty


def test_progress_redraws_on_a_terminal_and_logs_lines_elsewhere():
    log, tty = _Stream(False), _Stream(True)
    for stream in (log, tty):
        bar = ProgressBar(log_every_s=2.0, stream=stream)
        for k in range(1, 21):
            bar(0.5 * k, 10.0)
    lines = log.getvalue().splitlines()
    assert [line.split("/")[0].strip() for line in lines] == [
        "t =  2.00", "t =  4.00", "t =  6.00", "t =  8.00", "t = 10.00"]
    assert "\r" not in log.getvalue()
    assert tty.getvalue().count("\r") == 20 and tty.getvalue().count("\n") == 1

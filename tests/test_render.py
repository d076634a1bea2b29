"""Rendering: the Go2 is visible as its meshes, terrain boxes appear where placed, overlays and tiles,
and video output that fails before a run when it cannot be written."""

import sys

import numpy as np
import pytest

from locojump.errors import LocoJumpError
from locojump.render.gl import check_gl


@pytest.fixture(scope="module")
def gl():
    """Skip only where no OpenGL context can be made at all (the message says what is missing)."""
    try:
        check_gl()
    except LocoJumpError as e:
        pytest.skip(f"no headless OpenGL on this machine: {e}")


@pytest.fixture(scope="module")
def render_model():
    from locojump.render.scene_model import build_render_model

    return build_render_model()


def _flat_state(model, boxes=((0.0, 2.0, 0.0),), floor_z=-0.5):
    """The standing keyframe over terrain blocks [x0, x1, top] (boxes from the pit floor up, as the sim puts them)."""
    from locojump.render.frames import EnvState

    k = 8
    pos, size = np.tile([0.0, 0.0, -10.0], (k, 1)), np.full((k, 3), 0.1)
    for i, (x0, x1, top) in enumerate(boxes):
        pos[i] = [0.5 * (x0 + x1), 0.0, 0.5 * (top + floor_z)]
        size[i] = [0.5 * (x1 - x0), 1.0, 0.5 * (top - floor_z)]
    return EnvState(model.key("stand").qpos.copy(), pos, size, floor_z)


def _segmentation(renderer):
    """[H, W] geom id per pixel (-1: no geom) of the scene last drawn into `renderer.renderer`."""
    import mujoco

    r = renderer.renderer
    r.enable_segmentation_rendering()
    try:
        seg = r.render()
    finally:
        r.disable_segmentation_rendering()
    return np.where(seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM, seg[..., 0], -1)


def _draw(renderer, state):
    """Set `state`, aim tile 0's camera at the robot and draw the scene without overlays."""
    renderer.render_tile(0, state, 0.04, overlays=False)
    return renderer.renderer.scene.camera[0]


def _project(glcam, point, width, height):
    """Pixel (column, row) of world `point` through MuJoCo's GL camera (perspective frustum at the near plane)."""
    fwd, up = np.array(glcam.forward), np.array(glcam.up)
    right = np.cross(fwd, up)
    d = np.asarray(point) - np.array(glcam.pos)
    depth = d @ fwd
    x, y = glcam.frustum_near * (d @ right) / depth, glcam.frustum_near * (d @ up) / depth
    # mjv_updateScene leaves the half width 0 and mjr_render takes it from the viewport's aspect ratio
    half = glcam.frustum_width or 0.5 * (glcam.frustum_top - glcam.frustum_bottom) * width / height
    left, w = glcam.frustum_center - half, 2 * half
    col = (x - left) / w * width
    row = (glcam.frustum_top - y) / (glcam.frustum_top - glcam.frustum_bottom) * height
    return col, row


def test_standing_go2_is_drawn_as_its_meshes_with_body_and_all_four_legs(gl, render_model):
    from locojump.render.camera import ChaseCameraConfig
    from locojump.render.frames import SceneRenderer
    from locojump.render.scene_model import VISUAL_GROUP

    assert render_model.visual_meshes, "example-robot-data's Go2 meshes did not load"
    # from the front left and above, as the MuJoCo viewer opens: all four legs in sight
    view = ChaseCameraConfig(view_width=1.0, azimuth=135.0, elevation=-25.0, lead=0.0)
    renderer = SceneRenderer(1, 320, 240, camera=view, render_model=render_model)
    _draw(renderer, _flat_state(render_model.model))
    seg = _segmentation(renderer)
    model = render_model.model
    robot_geoms = np.flatnonzero(np.isin(model.geom_bodyid, sum(render_model.robot_body_ids.values(), [])))
    robot = np.isin(seg, robot_geoms)
    assert robot.mean() > 0.08, f"the robot covers only {robot.mean():.1%} of the frame"
    # what shows is the visual meshes; the collision primitives stay hidden
    assert (model.geom_group[seg[robot]] == VISUAL_GROUP).all()
    body_of_pixel = model.geom_bodyid[seg[robot]]
    for part, bodies in render_model.robot_body_ids.items():
        share = np.isin(body_of_pixel, bodies).mean()
        assert share > (0.2 if part == "body" else 0.02), f"{part} has {share:.1%} of the robot's pixels"
    renderer.close()


def test_without_meshes_the_collision_primitives_are_shown(gl, monkeypatch):
    import mujoco

    from locojump.render import scene_model
    from locojump.render.camera import ChaseCameraConfig
    from locojump.render.frames import SceneRenderer

    def unavailable(spec):
        raise LocoJumpError("example-robot-data's go2_description was not found")

    monkeypatch.setattr(scene_model, "_add_visual_meshes", unavailable)
    with pytest.warns(UserWarning, match="collision primitives"):
        rm = scene_model.build_render_model()
    assert not rm.visual_meshes and rm.model.nmesh == 0
    view = ChaseCameraConfig(view_width=1.0, azimuth=135.0, elevation=-25.0, lead=0.0)
    renderer = SceneRenderer(1, 160, 120, camera=view, render_model=rm)
    _draw(renderer, _flat_state(rm.model))
    seg = _segmentation(renderer)
    body_of_pixel = rm.model.geom_bodyid[seg[seg >= 0]]
    for part, bodies in rm.robot_body_ids.items():
        assert np.isin(body_of_pixel, bodies).sum() > 20, f"{part} is not drawn"
    assert mujoco.mjtGeom.mjGEOM_CAPSULE in rm.model.geom_type[seg[seg >= 0]]   # the thigh and calf capsules
    renderer.close()


def test_render_model_has_the_simulated_bodies_masses_and_state_layout(render_model):
    import mujoco

    from locojump.assets import go2_scene_path

    sim = mujoco.MjModel.from_xml_path(str(go2_scene_path()))
    rm = render_model.model
    assert (rm.nq, rm.nv, rm.nbody, rm.njnt) == (sim.nq, sim.nv, sim.nbody, sim.njnt)
    assert [rm.body(i).name for i in range(rm.nbody)] == [sim.body(i).name for i in range(sim.nbody)]
    assert np.allclose(rm.body_mass, sim.body_mass) and np.allclose(rm.body_inertia, sim.body_inertia)
    visual = rm.geom_type == mujoco.mjtGeom.mjGEOM_MESH
    assert visual.sum() > 16 and not rm.geom_contype[visual].any() and not rm.geom_conaffinity[visual].any()
    assert sim.nmesh == 0       # the simulated model itself never gets the meshes


def test_terrain_box_appears_where_it_is_placed_without_z_fighting(gl, render_model):
    from locojump.render.frames import SceneRenderer

    model = render_model.model
    renderer = SceneRenderer(1, 320, 240, render_model=render_model)
    # a 0.3 m high step 0.8-1.4 m ahead; the ground block's top is at 0, where the simulated floor would
    # be without the pit: the floor must not show through it
    state = _flat_state(model, boxes=((-1.0, 0.8, 0.0), (0.8, 1.4, 0.3)))
    glcam = _draw(renderer, state)
    seg = _segmentation(renderer)
    ground, step = render_model.terrain_geom_ids[:2]
    col, row = (int(round(v)) for v in _project(glcam, [1.1, 0.0, 0.3], 320, 240))   # centre of its top
    assert 0 <= col < 320 and 0 <= row < 240
    assert (seg[row - 1: row + 2, col - 1: col + 2] == step).all()
    # every pixel of the box lies inside the projection of its corners (the box from the pit floor up)
    corners = np.array([[x, y, z] for x in (0.8, 1.4) for y in (-1.0, 1.0) for z in (-0.8, 0.3)])
    cols, rows = np.array([_project(glcam, c, 320, 240) for c in corners]).T
    r_box, c_box = np.nonzero(seg == step)
    assert r_box.size > 0.02 * seg.size
    assert c_box.min() >= cols.min() - 2 and c_box.max() <= cols.max() + 2
    assert r_box.min() >= rows.min() - 2 and r_box.max() <= rows.max() + 2
    # in front of the robot on the ground block: the block, not the floor flickering through it
    c, r = (int(round(v)) for v in _project(glcam, [0.3, -0.6, 0.0], 320, 240))
    patch = seg[r - 3: r + 4, c - 3: c + 4]
    assert (patch == ground).mean() > 0.95
    renderer.close()


def test_render_only_terrain_has_no_face_in_the_floor_plane(gl, render_model):
    from locojump.render.frames import BOX_SINK_M, SceneRenderer

    renderer = SceneRenderer(1, 32, 32, render_model=render_model)
    state = _flat_state(render_model.model, boxes=((-1.0, 0.8, 0.0), (0.8, 1.4, 0.1)), floor_z=-0.5)
    renderer.set_state(state)
    m, d = renderer.model, renderer.data
    ids = render_model.terrain_geom_ids[:2]
    top = m.geom_pos[ids, 2] + m.geom_size[ids, 2]
    bottom = m.geom_pos[ids, 2] - m.geom_size[ids, 2]
    assert np.allclose(top, [0.0, 0.1]) and np.allclose(bottom, -0.5 - BOX_SINK_M)
    assert d.geom_xpos[render_model.floor_geom_id, 2] == pytest.approx(-0.5)   # the plane really moved
    renderer.close()


def test_overlays_and_tiles(gl, render_model):
    from types import SimpleNamespace

    from locojump.reference.terrain import Terrain
    from locojump.render.frames import SceneRenderer
    from locojump.render.overlays import ReferenceOverlay

    dt = 0.002
    t = np.arange(0, 1.0, dt)
    pos = np.stack([0.6 * t, 0 * t, 0.32 + 0.0 * t], axis=1)
    ref = SimpleNamespace(dt=dt, pos=pos, terrain=Terrain(np.array([[-1.0, 2.0, 0.0]])),
                          segments=[{"type": "jump", "target": {"p_d": [0.5, 0.0, 0.32]}}])
    overlay = ReferenceOverlay.from_reference(ref)
    assert overlay.touchdowns.shape == (1, 3) and overlay.touchdown_ground.tolist() == [0.0]
    assert len(overlay.path) < len(pos) / 10 and np.allclose(overlay.path[-1], pos[-1])
    renderer = SceneRenderer(2, 96, 64, overlay=overlay, render_model=render_model)
    state = _flat_state(render_model.model)
    state.reference_point = np.array([0.1, 0.0, 0.32])
    frame = renderer.render([state, state], 0.04, ["env 0", "env 1"])
    assert frame.shape == (64, 192, 3) and frame.dtype == np.uint8
    before = renderer.renderer.scene.ngeom
    renderer.render_tile(0, state, 0.04, overlays=False)
    assert renderer.renderer.scene.ngeom < before     # the markers are user geoms added to the scene
    renderer.close()


def test_video_path_fails_before_the_run_when_imageio_is_missing(monkeypatch, tmp_path):
    import locojump.evaluate as ev
    from locojump.render.video import check_video_path

    monkeypatch.setitem(sys.modules, "imageio", None)        # `import imageio` now raises ImportError
    monkeypatch.setitem(sys.modules, "imageio.v2", None)
    with pytest.raises(LocoJumpError, match="pip install imageio"):
        check_video_path(tmp_path / "v.mp4")

    def no_run(*args, **kwargs):
        raise AssertionError("simulated although the video cannot be written")

    monkeypatch.setattr(ev, "evaluate_sequence", no_run)
    sequence = tmp_path / "s.yaml"
    sequence.write_text("primitives:\n  - {type: stand, duration: 0.2}\n")
    assert ev.main(["--sequence", str(sequence), "--device", "cpu", "--video", str(tmp_path / "v.mp4")]) == 2
    with pytest.raises(LocoJumpError, match="videos are written as"):
        check_video_path(tmp_path / "v.avi")
    assert not list(tmp_path.glob("*.mp4")) and not list(tmp_path.glob(".*"))


def test_gl_failure_is_one_line_that_says_what_to_install(monkeypatch):
    import mujoco

    def broken(*args, **kwargs):
        raise mujoco.FatalError("gladLoadGL error\nsecond line")

    monkeypatch.setattr(mujoco, "Renderer", broken)
    with pytest.raises(LocoJumpError) as info:
        check_gl()
    message = str(info.value)
    assert "\n" not in message and "MUJOCO_GL" in message and "libegl1" in message


def test_gif_is_written_whole_and_a_failed_one_leaves_nothing(tmp_path):
    from PIL import Image

    from locojump.render.video import VideoWriter

    frames = [np.full((32, 48, 3), v, dtype=np.uint8) for v in (0, 120, 250)]
    with VideoWriter(tmp_path / "v.gif", 25.0) as video:
        for f in frames:
            video.append(f)
        assert not (tmp_path / "v.gif").exists()           # only once complete
    with Image.open(tmp_path / "v.gif") as im:
        assert im.n_frames == 3 and im.size == (48, 32)
    with pytest.raises(RuntimeError), VideoWriter(tmp_path / "w.gif", 25.0) as video:
        video.append(frames[0])
        raise RuntimeError("the run failed")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.gif"]


def test_evaluate_streams_tiled_frames_of_the_first_envs(gl, tmp_path):
    from locojump.evaluate import evaluate_sequence

    sequence = tmp_path / "short.yaml"
    sequence.write_text("primitives:\n  - {type: stand, duration: 0.1}\n  - {type: trot, duration: 0.4, speed: 0.5}\n")
    frames = []
    result = evaluate_sequence(sequence, num_envs=3, device="cpu", video_every=100, video_envs=2,
                               frame_sink=frames.append, video_size=(96, 64))
    assert len(frames) == -(-len(result.t) // 100) and not result.frames
    assert all(f.shape == (64, 192, 3) for f in frames)
    left, right = frames[0][:, :96].astype(int), frames[0][:, 96:].astype(int)
    assert left.std() > 10 and np.abs(left - right).mean() < 10     # two views of the same scene
    from locojump.render import open_video

    with pytest.raises(LocoJumpError, match="--video_envs"):
        open_video(tmp_path / "v.gif", envs=2, num_envs=1)


def test_recorder_films_the_chosen_envs_in_order_with_their_names(gl):
    """A paired video shows env 0 (controller alone) beside env `group` (policy): the tiles must read those
    worlds, in that order, not the first two."""
    from locojump.envs.sim import SimConfig
    from locojump.envs.tracking import TrackedGo2
    from locojump.reference import ReferenceLibrary
    from locojump.render.recorder import WorldRecorder

    library = ReferenceLibrary.build([{"primitives": [{"type": "stand", "duration": 0.2}]}])
    world = TrackedGo2(library, SimConfig(num_envs=3, device="cpu"))
    world.reset()
    world.sim.qpos[2, 0] += 1.0                     # env 2 stands a metre ahead of the others
    recorder = WorldRecorder(world, None, every=20, width=96, height=64, env_ids=[2, 0],
                             names=["policy", "controller alone"])
    states = recorder.states()
    assert np.allclose(states[0].qpos, world.sim.qpos[2].numpy()) and np.allclose(states[1].qpos,
                                                                                 world.sim.qpos[0].numpy())
    assert recorder.render().shape == (64, 192, 3)
    recorder.close()
    with pytest.raises(LocoJumpError, match="cannot show envs"):
        WorldRecorder(world, None, env_ids=[3])
    with pytest.raises(LocoJumpError, match="names for"):
        WorldRecorder(world, None, env_ids=[0, 1], names=["one"])

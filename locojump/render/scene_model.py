"""The render-only MuJoCo model: the simulated scene plus the Go2's visual meshes and clean visuals.

The physics (MuJoCo Warp, thousands of worlds) loads resources/robots/go2/scene.xml, whose robot is
collision primitives only. Pictures are drawn from a second model built here from the same file:
same bodies, joints and qpos layout (so a simulated state copies over as it is), with

- the Go2's coloured visual meshes from example-robot-data (read from its Collada files with
  locojump.render.collada and placed with Pinocchio's URDF visual model, fixed links merged exactly as
  the generator merges them) as geoms with contype 0 / conaffinity 0 in group 2; the collision
  primitives stay in their hidden group 3. If the meshes cannot be had, the collision primitives are
  shown instead (with a warning), so a video always shows the robot;
- no floor reflection and a shadow map sized to the view, so large flat faces do not break up into
  patches, and near/far clip planes at 5 cm / 40 m (depth precision where the robot is).

The meshes never enter the simulated model, so they cannot slow the GPU physics down: that model is
loaded by Go2Sim from scene.xml, untouched by anything here.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import mujoco
import numpy as np

from locojump import LEG_NAMES
from locojump.assets.paths import example_robot_data_dir, go2_scene_path, go2_urdf_path, require_file
from locojump.errors import LocoJumpError

VISUAL_GROUP = 2       # shown by MuJoCo's default visual options; the collision primitives sit in group 3
HIDDEN_GROUP = 3
ZNEAR_M, ZFAR_M = 0.05, 40.0
TERRAIN_RGBA = (0.62, 0.57, 0.50, 1.0)


@dataclass(frozen=True)
class RenderModel:
    """The render-only model and what the renderer needs to know about it."""

    model: mujoco.MjModel
    terrain_geom_ids: list[int]
    floor_geom_id: int
    robot_body_ids: dict[str, list[int]] = field(repr=False)  # "body", "FL", ... -> MuJoCo body ids
    visual_meshes: bool = True      # False: the collision primitives are shown instead


def _body_of(joint_name: str) -> str:
    """MuJoCo body of a Pinocchio joint: the generator names bodies after their joint (FL_hip_joint -> FL_hip)."""
    return "base" if joint_name == "root_joint" else joint_name.removesuffix("_joint")


@lru_cache(maxsize=1)
def go2_visuals() -> tuple[tuple[str, str, np.ndarray, np.ndarray], ...]:
    """(body, mesh file stem, position [3], quaternion wxyz [4]) of every URDF visual of the Go2.

    Pinocchio merges each fixed link (rotors, feet) into its moving parent and gives every visual's
    placement in that parent's frame, which is the MuJoCo body frame the generator writes (bodies at
    the joint placements, no rotation: the Go2's joint origins have none)."""
    import pinocchio as pin

    from locojump.assets.go2_description import load_pinocchio_go2

    model, _, _ = load_pinocchio_go2()
    share = example_robot_data_dir().parents[2]    # package://example-robot-data/... resolves under share/
    geoms = pin.buildGeomFromUrdf(model, str(go2_urdf_path()), pin.GeometryType.VISUAL, package_dirs=[str(share)])
    out = []
    for obj in geoms.geometryObjects:
        if not np.allclose(obj.meshScale, 1.0):
            raise LocoJumpError(f"visual {obj.name} has mesh scale {obj.meshScale}; only unscaled meshes are supported")
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(obj.placement.rotation).ravel())
        out.append((_body_of(model.names[obj.parentJoint]), Path(obj.meshPath).stem,
                    obj.placement.translation.copy(), quat))
    return tuple(out)


def _add_visual_meshes(spec: mujoco.MjSpec) -> None:
    from locojump.render.collada import read_collada

    visuals_dir = example_robot_data_dir() / "visuals"
    added: dict[str, list[tuple[str, np.ndarray]]] = {}
    for body_name, stem, pos, quat in go2_visuals():
        if stem not in added:
            added[stem] = []
            for k, part in enumerate(read_collada(visuals_dir / f"{stem}.dae")):
                mesh = spec.add_mesh()
                mesh.name = f"visual_{stem}_{k}"
                mesh.uservert = part.vertices.astype(np.float32).ravel().tolist()
                mesh.userface = part.faces.ravel().tolist()
                # open visual shells have no volume; their inertia is never used (contype 0, mass 0)
                mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
                added[stem].append((mesh.name, part.rgba))
        body = spec.body(body_name)
        if body is None:
            raise LocoJumpError(f"the scene has no body {body_name!r} for the visual mesh {stem}")
        for mesh_name, rgba in added[stem]:
            body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mesh_name, pos=pos, quat=quat,
                          contype=0, conaffinity=0, group=VISUAL_GROUP, density=0.0, mass=0.0, rgba=rgba)


def _add_looks(spec: mujoco.MjSpec) -> None:
    """A sky gradient (instead of black) and the terrain blocks' material."""
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                     rgb1=[0.6, 0.75, 0.9], rgb2=[0.82, 0.88, 0.95], width=64, height=64)
    spec.add_texture(name="terrain", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                     rgb1=TERRAIN_RGBA[:3], rgb2=[0.93 * c for c in TERRAIN_RGBA[:3]], width=64, height=64)
    spec.visual.rgba.haze = [0.82, 0.88, 0.95, 1.0]   # the horizon fades into the sky, not into white
    material = spec.add_material(name="terrain", texuniform=True, texrepeat=[2.0, 2.0])
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "terrain"


def _robot_geoms(spec: mujoco.MjSpec):
    base = spec.body("base")
    return [g for g in base.find_all(mujoco.mjtObj.mjOBJ_GEOM)] if base is not None else []


def build_render_spec(scene_path: Path | None = None, visual_meshes: bool = True) -> tuple[mujoco.MjSpec, bool]:
    """(spec, whether the visual meshes are in it) for the render model of `scene_path`."""
    path = require_file(Path(scene_path) if scene_path else go2_scene_path(), "MuJoCo model")
    spec = mujoco.MjSpec.from_file(str(path))
    robot = _robot_geoms(spec)
    meshes = False
    if visual_meshes:
        try:
            _add_visual_meshes(spec)
            meshes = True
        except Exception as e:  # no example-robot-data / Pinocchio (e.g. a GPU machine): show the primitives
            warnings.warn(f"Go2 visual meshes unavailable ({e}); rendering the collision primitives", stacklevel=2)
    for geom in robot:
        # with meshes: hide the primitives (and the generator's hip cylinders, which the meshes cover);
        # without: show the primitives, which are all the robot there is to see
        geom.group = HIDDEN_GROUP if meshes else 1
    _add_looks(spec)
    for geom in spec.worldbody.geoms:
        if geom.name.startswith("terrain_"):
            # a faint 0.5 m checker on the blocks: without it a chase camera shows no ground moving by
            geom.material, geom.rgba = "terrain", (1.0, 1.0, 1.0, 1.0)
    for material in spec.materials:
        material.reflectance = 0.0     # a reflective floor mirrors the boxes and flickers at their edges
    spec.visual.quality.shadowsize = 2048
    spec.visual.map.shadowclip = 1.0   # the shadow map covers the extent (2 m) around the view: sharp shadows
    spec.stat.extent = 2.0
    spec.visual.map.znear = ZNEAR_M / spec.stat.extent   # MuJoCo takes both relative to the extent
    spec.visual.map.zfar = ZFAR_M / spec.stat.extent
    return spec, meshes


def build_render_model(scene_path: Path | None = None, visual_meshes: bool = True) -> RenderModel:
    """Compile the render model (see the module docstring)."""
    spec, meshes = build_render_spec(scene_path, visual_meshes)
    model = spec.compile()
    name2id = mujoco.mj_name2id
    terrain = [i for i in range(model.ngeom) if (model.geom(i).name or "").startswith("terrain_")]
    floor = name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    bodies = {"body": [name2id(model, mujoco.mjtObj.mjOBJ_BODY, "base")]}
    for leg in LEG_NAMES:
        bodies[leg] = [name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{leg}_{part}") for part in ("hip", "thigh", "calf")]
    if min(min(v) for v in bodies.values()) < 0 or floor < 0:
        raise LocoJumpError(f"{scene_path or go2_scene_path()} is not the Go2 scene (no base, legs or floor)")
    return RenderModel(model, terrain, floor, bodies, meshes)

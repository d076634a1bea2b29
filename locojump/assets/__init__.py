"""Robot description: where the Go2 files are and the numbers read from them."""

from locojump.assets.go2_description import Go2Description, go2_description
from locojump.assets.paths import go2_mjcf_path, go2_scene_path, go2_srdf_path, go2_urdf_path

__all__ = ["Go2Description", "go2_description", "go2_mjcf_path", "go2_scene_path", "go2_srdf_path",
           "go2_urdf_path"]

"""scripts/prebuild_cuda_kernels.py: a kernel built here without a GPU lands where a CUDA load will look for it."""

import tarfile

import pytest
import warp as wp
from script_modules import load_script

from locojump.controllers.stance_qp_tiled import tiled_stance_qp_kernel
from locojump.reference.tracker_kernel import tracker_advance_kernel

prebuild = load_script("scripts/prebuild_cuda_kernels")


def test_own_kernels_get_their_cuda_block_size():
    """On the CPU this project's kernels ask for 1 lane a block; their CUDA launches use 32 (a module's hash,
    and so its cached binary, depends on the block size). A module asked for nothing gets its default."""
    tiled = tiled_stance_qp_kernel.module
    assert prebuild.cuda_block_dim(tiled, 1) == prebuild.OWN_CUDA_BLOCK_DIM == 32
    assert prebuild.cuda_block_dim(tiled, 64) == 64
    assert prebuild.cuda_block_dim(tracker_advance_kernel.module, None) == tracker_advance_kernel.module.options[
        "block_dim"]
    assert tiled.get_module_identifier(32) != tiled.get_module_identifier(1)


def test_a_built_module_is_packed_under_the_name_a_cuda_load_asks_for(tmp_path):
    module = tracker_advance_kernel.module
    cache = tmp_path / "cache"
    row = prebuild.build_module(module, 256, 90, cache)
    assert row["built"], row
    packed = prebuild.pack(cache, tmp_path / "out" / "kernels.tar.gz", 90, 12.0, wp.config.version)
    # the file Warp's CUDA load of this module (block size 256) opens on an sm_90 card with CUBIN output
    identifier = module.get_module_identifier(256)
    binary = module._get_compile_output_name(None, output_arch=90, use_ptx=False, block_dim=256)
    with tarfile.open(packed["file"]) as tar:
        names = set(tar.getnames())
    assert f"{wp.config.version}/{identifier}/{binary}" in names
    assert not any(n.endswith(".cu") for n in names)   # sources stay behind
    parts = prebuild.split_for_carry(tmp_path / "out" / "kernels.tar.gz", tmp_path / "out", 3, 2.5)
    joined = b"".join((tmp_path / "out" / f"k{i}" / f"kernels.part{i}").read_bytes() for i in (1, 2, 3))
    assert joined == (tmp_path / "out" / "kernels.tar.gz").read_bytes() and len(parts) == 3
    with pytest.raises(SystemExit, match="more --parts"):
        prebuild.split_for_carry(tmp_path / "out" / "kernels.tar.gz", tmp_path / "out", 1, 1e-6)

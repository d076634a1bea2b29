"""Registers, stack frame and spills of the Warp kernels that run the stance QP, for a CUDA architecture,
without a GPU: Warp's code generator writes the module's CUDA source, Warp's bundled NVRTC compiles it to
PTX, and a local ``ptxas -v`` assembles it. JSON.

    python benchmarks/ptxas_report.py                 # sm_90 (H100), both kernels
    python benchmarks/ptxas_report.py --arch 80 --keep /tmp/ptx   # keep the .cu / .ptx files
    python benchmarks/ptxas_report.py --tiled-max-registers 128,64  # and the tiled kernel under register caps
    python benchmarks/ptxas_report.py --lanes-max-registers 128     # and the lanes kernel (CUDA build) so
    python benchmarks/ptxas_report.py --only lanes_stance_qp_kernel  # one kernel

Why: the fused QP is latency-bound per thread and local-memory-bound across threads (see
stance_qp_kernel's docstring), so the register count and the bytes of stack and spills per thread are the
numbers a kernel change moves first, and they can be read on a machine without a GPU. Needs ``ptxas``
(CUDA toolkit) on PATH. Warp's NVRTC may be newer than the local ptxas: the PTX ``.version`` line is then
lowered to the one ptxas accepts (the kernels use no newer PTX feature).
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import warp as wp

wp.config.log_level = wp.LOG_WARNING

from common import comma_separated  # noqa: E402  (benchmarks/common.py: this script's folder)
from warp._src import build  # noqa: E402
from warp._src.context import ModuleBuilder  # noqa: E402

from locojump.controllers import stance_qp_kernel as sqk  # noqa: E402
from locojump.controllers import stance_qp_lanes as sql  # noqa: E402
from locojump.controllers import stance_qp_tiled as sqt  # noqa: E402
from locojump.controllers import warp_controller as wc  # noqa: E402

KERNELS = {"stance_qp_kernel": sqk.stance_qp_kernel, "controller_step_kernel": wc.controller_step_kernel,
           "tiled_stance_qp_kernel": sqt.tiled_stance_qp_kernel,
           "lanes_stance_qp_kernel": sql.lanes_qp_kernel(sql.CUDA_LANES)}
BLOCK_DIM = 32  # the CUDA block size of FusedStanceQP and LanesStanceQP, TiledStanceQP's threads per env


def _ptxas_version() -> str:
    out = subprocess.run(["ptxas", "--version"], capture_output=True, text=True, check=True).stdout
    major, minor = re.search(r"release (\d+)\.(\d+)", out).groups()
    # PTX ISA of CUDA 12.x is 8.x, of 13.x 9.x: the minor PTX version follows the toolkit's minor version
    return f"{int(major) - 4}.{minor}"


def report(kernel, arch: int, work: Path) -> dict:
    module = kernel.module
    options = module.resolve_options(wp.config, block_dim=BLOCK_DIM) | {"output_arch": arch, "block_dim": BLOCK_DIM}
    name = kernel.key
    cu = work / f"{name}.cu"
    cu.write_text(ModuleBuilder(module, options, target="cuda").codegen("cuda"))
    ptx = work / f"{name}.ptx"
    build.build_cuda(str(cu), arch, str(ptx), pch_dir=None, use_precompiled_headers=False, config="release",
                     optimization_level=3)
    text = ptx.read_bytes().replace(b"\0", b"").decode()
    text = re.sub(r"^\.version \S+", f".version {_ptxas_version()}", text, count=1, flags=re.M)
    ptx.write_text(text)
    # -c: relocatable code, since the tiled kernel's Cholesky is cuSolverDx code that Warp links at load time
    # (the counts are the kernel's own either way)
    # (whole-program for the others: CUDA 13's shared-memory spilling, a lanes kernel variant, refuses -c)
    relocatable = ["-c"] if "tiled" in name else []
    res = subprocess.run(["ptxas", *relocatable, f"-arch=sm_{arch}", "-v", str(ptx), "-o", str(work / f"{name}.cubin")],
                         capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(res.stderr)
    info = res.stderr
    block = info[info.index(f"Function properties for {name}"):]
    nums = {
        "registers": r"Used (\d+) registers",
        "stack_frame_bytes": r"(\d+) bytes stack frame",
        "spill_store_bytes": r"(\d+) bytes spill stores",
        "spill_load_bytes": r"(\d+) bytes spill loads",
    }
    out = {k: int(re.search(p, block).group(1)) for k, p in nums.items()}
    smem = re.search(r"(\d+) bytes smem", block)  # the first after the kernel's header, as above
    out["smem_bytes"] = int(smem.group(1)) if smem else 0  # shared memory, spills there included
    # the kernel's own depot (the module's helper functions that NVRTC did not inline have theirs before it)
    entry = re.search(rf"\.entry\s+{name}_\w+_cuda_kernel_forward", text)
    start = entry.end() if entry else 0
    after = re.compile(r"^\.(?:visible\s+)?(?:entry|func)\b", re.M).search(text, start)
    depot = re.compile(r"__local_depot\d+\[(\d+)\]").search(text, start, after.start() if after else len(text))
    out["ptx_local_arrays_bytes"] = int(depot.group(1)) if depot else 0  # before register allocation
    out["ptx_lines"] = text.count("\n")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arch", type=int, default=90)
    ap.add_argument("--keep", type=str, default="", help="directory for the .cu/.ptx/.cubin files")
    ap.add_argument("--tiled-max-registers", type=comma_separated(), default="", metavar="R,R,...",
                    help="the tiled kernel under each of these register caps per lane as well")
    ap.add_argument("--lanes-max-registers", type=comma_separated(), default="", metavar="R,R,...",
                    help="the lanes kernel (its CUDA build, 4 lanes an env) under each of these caps as well")
    ap.add_argument("--lanes-smem-spill-blocks", type=comma_separated(), default="", metavar="N,N,...",
                    help="the lanes kernel with its spills in shared memory for N single-warp blocks per SM")
    ap.add_argument("--only", type=comma_separated(str), default="", metavar="NAME,NAME,...",
                    help=f"only these of the base kernels ({', '.join(KERNELS)}); the variants above are added")
    args = ap.parse_args()
    unknown = sorted(set(args.only) - set(KERNELS))
    if unknown:
        ap.error(f"unknown kernel {', '.join(unknown)}; allowed: {', '.join(KERNELS)}")
    kernels = {k: v for k, v in KERNELS.items() if not args.only or k in args.only}
    for r in args.tiled_max_registers:
        capped = sqt.tiled_qp_kernel(r)
        kernels[capped.key] = capped
    for r in args.lanes_max_registers:
        kernels[f"lanes_stance_qp_kernel_maxreg{r}"] = sql.lanes_qp_kernel(sql.CUDA_LANES, r)
    for n in args.lanes_smem_spill_blocks:
        kernels[f"lanes_stance_qp_kernel_smem{n}"] = sql.lanes_qp_kernel(sql.CUDA_LANES, smem_spill_blocks=n)
    if shutil.which("ptxas") is None:
        sys.exit("ptxas not found (CUDA toolkit)")
    wp.init()
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp())
    work.mkdir(parents=True, exist_ok=True)
    result = {"arch": f"sm_{args.arch}", "warp": wp.__version__,
              "kernels": {k: report(v, args.arch, work) for k, v in kernels.items()}}
    if not args.keep:
        shutil.rmtree(work)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()

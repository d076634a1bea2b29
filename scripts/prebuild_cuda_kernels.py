"""Compile the GPU benchmarks' CUDA kernels here, without a GPU, into a Warp kernel cache to carry to the GPU
machine: a fresh machine then loads them instead of compiling them. Why: a fresh H100 spent ~150 s of a
session's 30 device minutes compiling the loop's modules (H200: more than 230 s, session 23).

    python scripts/prebuild_cuda_kernels.py [--out .cache/cuda-kernels] [--arch 90] [--parts 3]

How: the benchmark env (fused and tiled QP) steps a few times on the CPU and the stance-QP solvers solve once,
while every module preload and launch is intercepted with the block size its caller asks for (on the CPU Warp
runs every block as one lane, so that is read before Warp's CPU override; this project's own kernels ask for
1 on the CPU and get their CUDA size here). The first time a module is asked for (at its current hash) it is
compiled for ``sm_<arch>`` with Warp's own NVRTC, under the names a CUDA load computes. A CUDA load finds a
module's binary by its content hash and block size (the cache's ``wp_<name>_<hash>/…sm<arch>.cubin``),
neither of which depends on the machine. Warp on the GPU machine (driver CUDA 13.0, older than Warp's
toolkit 13.4) loads CUBIN, not PTX, so that is what is built. A module missed here, or launched there with
another block size or hash, is compiled there as before: the cache only saves time, it cannot change a
result (the same source, the same compiler).

Only the ``.cubin`` and ``.meta`` files are kept (the ``.cu`` sources and cuSolverDx's LTO objects are for
compiling), packed as one gzipped tar (~3 MB), ``<out>/kernels.tar.gz``, and that split into ``--parts``
parts ``<out>/k<i>/kernels.part<i>``, one to carry beside each device wheels' piece: a device call carries
64 MiB in all, the tracked tree is ~9 MB and a piece ~55 MB, which leaves ~3 MB. On the GPU machine,
``source scripts/park_kernels.sh`` in each call parks the part carried and, once all are there, unpacks them
into $WARP_CACHE_PATH. After a run there, a module folder with a ``.cu`` file is one that was compiled there
after all.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OWN_CUDA_BLOCK_DIM = 32
"""What this project's QP and controller kernels launch with on CUDA (stance_qp_kernel._CUDA_BLOCK_DIM,
stance_qp_tiled.TILED_BLOCK_DIM), where they ask for 1 on the CPU."""


def cuda_block_dim(module, requested: int | None) -> int:
    """The block size a CUDA launch of `module` runs with, from what its caller asked for on the CPU: the
    module's default when nothing is asked; this project's kernels ask for 1 on the CPU and run with
    OWN_CUDA_BLOCK_DIM on CUDA."""
    bd = module.options["block_dim"] if requested is None else int(requested)
    if bd == 1 and module.name.startswith(("locojump.", "tiled_stance_qp_kernel")):
        bd = OWN_CUDA_BLOCK_DIM
    return bd


def build_module(module, block_dim: int, arch: int, cache: Path) -> dict:
    """Compile `module` for sm_<arch> at `block_dim` into `cache`, under the folder and file name a CUDA load of
    it would look for now (``Module.load``: the module's current hash and resolved options for that block size,
    CUBIN). Why now and not after the run: a module's hash can change once other modules are loaded (the
    controller's did, 4a3686c at its load, f1178c4 after the CPU run), and the GPU machine loads each module
    at the same point of the same program."""
    start = time.perf_counter()
    identifier = module.get_module_identifier(block_dim)
    row = {"module": module.name, "block_dim": block_dim, "identifier": identifier}
    try:
        module.get_module_hash(block_dim)   # fills resolved_options[block_dim]
        name = module._get_compile_output_name(None, output_arch=arch, use_ptx=False, block_dim=block_dim)
        module._compile(None, str(cache / identifier), output_name=name, output_arch=arch, use_ptx=False,
                        options=module.resolved_options[block_dim])
        row["built"] = True
    except Exception as error:  # noqa: BLE001 (a module that fails here is compiled on the GPU machine)
        row["built"] = False
        print(f"{module.name} (block {block_dim}) not built: {error}", file=sys.stderr)
    row["seconds"] = round(time.perf_counter() - start, 1)
    print(json.dumps(row), file=sys.stderr, flush=True)
    return row


def build_while_recording(arch: int, cache: Path, num_envs: int, steps: int,
                          tiled_max_registers: tuple[int, ...]) -> list[dict]:
    """Run the benchmark loop and the stance-QP solvers on the CPU; build each module a preload or launch asks
    for, at its CUDA block size, the first time it is asked for with its current hash. One row per build."""
    import torch
    import warp as wp
    from warp._src import context

    rows: list[dict] = []
    built: set[tuple[str, int, str]] = set()

    def note(module, block_dim) -> None:
        bd = cuda_block_dim(module, block_dim)
        key = (module.name, bd, module.get_module_identifier(bd))
        if key not in built:
            built.add(key)
            rows.append(build_module(module, bd, arch, cache))

    originals = {"load_module": wp.load_module, "launch": context.launch, "launch_tiled": wp.launch_tiled}

    def load_module(module=None, device=None, recursive=False, block_dim=None):
        if isinstance(module, context.Module):
            note(module, block_dim)
        return originals["load_module"](module, device, recursive, block_dim)

    def launch(kernel, *args, block_dim=None, **kwargs):
        note(kernel.module, block_dim)
        return originals["launch"](kernel, *args, block_dim=block_dim, **kwargs)

    def launch_tiled(*args, **kwargs):
        kernel = kwargs.get("kernel", args[0] if args else None)
        note(kernel.module, kwargs.get("block_dim"))
        return originals["launch_tiled"](*args, **kwargs)

    wp.load_module, wp.launch, wp.launch_tiled = load_module, launch, launch_tiled
    try:
        sys.path.insert(0, str(ROOT / "benchmarks"))
        from env_throughput import NUM_ACTIONS, make_env

        from locojump.envs.locojump_env import Go2LocoJumpCfg, build_library

        library = build_library(Go2LocoJumpCfg(), 8, "cpu")
        for qp_solver in ("fused", "tiled"):
            env = make_env(num_envs, "cpu", library, qp_solver=qp_solver)
            actions = torch.zeros(num_envs, NUM_ACTIONS)
            for _ in range(steps):
                actions.normal_()
                env.step(actions)
            env.reset()
        import stance_qp as qp_bench

        from locojump.controllers.stance_qp_kernel import FusedStanceQP
        from locojump.controllers.stance_qp_tiled import TiledStanceQP

        data = qp_bench.instances(8)
        solvers = [FusedStanceQP(8, "cpu", **qp_bench.CONSTANTS), TiledStanceQP(8, "cpu", **qp_bench.CONSTANTS)]
        solvers += [TiledStanceQP(8, "cpu", max_registers=r, **qp_bench.CONSTANTS) for r in tiled_max_registers]
        for qp in solvers:
            qp.solve(*[data[k] for k in qp_bench.ARGS])
        wp.synchronize()
    finally:
        wp.load_module, wp.launch, wp.launch_tiled = (originals["load_module"], originals["launch"],
                                                      originals["launch_tiled"])
    return rows


def pack(cache: Path, target: Path, arch: int, max_mb: float, version: str) -> dict:
    """The cache's .cubin and .meta files as one gzipped tar (cubins shrink ~10x: 37 MB to 3.7 MB), at most
    `max_mb` MB, under the folder `version` (Warp's cache is $WARP_CACHE_PATH/<warp version>/); written under a
    temporary name, then renamed."""
    files = sorted(p for p in cache.rglob("*") if p.is_file() and (p.suffix == ".meta" or
                                                                  p.name.endswith(f".sm{arch}.cubin")))
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(target.name + ".tmp")
    with tarfile.open(tmp, "w:gz") as tar:
        for f in files:
            tar.add(f, arcname=str(Path(version) / f.relative_to(cache)))
    mb = tmp.stat().st_size / 1e6
    if mb > max_mb:
        tmp.unlink()
        raise SystemExit(f"error: the kernels take {mb:.1f} MB packed, more than --max-mb {max_mb}; allowed: a "
                         f"larger --max-mb (a device call carries 64 MiB, the device wheels' pieces ~55 MB each)")
    tmp.replace(target)
    return {"file": str(target), "files": len(files), "mb": round(mb, 2)}


def split_for_carry(archive: Path, out: Path, parts: int, max_part_mb: float) -> list[dict]:
    """`archive` cut into `parts` consecutive parts out/k<i>/kernels.part<i> (temporary names, then renamed)."""
    data = archive.read_bytes()
    size = -(-len(data) // parts)
    if size > max_part_mb * 1e6:
        raise SystemExit(f"error: {parts} parts of {archive.name} would be {size / 1e6:.2f} MB each, more than "
                         f"--max-part-mb {max_part_mb}; allowed: more --parts")
    rows = []
    for i in range(1, parts + 1):
        target = out / f"k{i}" / f"kernels.part{i}"
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(target.name + ".tmp")
        tmp.write_bytes(data[(i - 1) * size:i * size])
        tmp.replace(target)
        (target.parent / "count").write_text(f"{parts}\n")   # for scripts/park_kernels.sh
        rows.append({"part": str(target), "mb": round(target.stat().st_size / 1e6, 2)})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / ".cache" / "cuda-kernels"),
                    help="folder of the packed kernels and their parts (under .cache/, which git ignores, so a "
                         "device call takes a part only when its carry names it)")
    ap.add_argument("--arch", type=int, default=90, help="CUDA architecture (90: H100 and H200)")
    ap.add_argument("--max-mb", type=float, default=12.0, help="largest packed size allowed")
    ap.add_argument("--parts", type=int, default=3, help="parts to carry, one per device call")
    ap.add_argument("--max-part-mb", type=float, default=2.5, help="largest part allowed")
    ap.add_argument("--num-envs", type=int, default=4)
    ap.add_argument("--steps", type=int, default=3, help="policy steps of each recorded env")
    ap.add_argument("--tiled-max-registers", default="128",
                    help="register caps of the tiled QP kernel to build as well (stance_qp.py --tiled-max-registers)")
    args = ap.parse_args()
    if args.max_mb <= 0 or args.parts < 1 or args.max_part_mb <= 0:
        raise SystemExit(f"error: --max-mb and --max-part-mb must be > 0 and --parts >= 1; got {args.max_mb}, "
                         f"{args.max_part_mb}, {args.parts}")
    # the CPU modules go to the project's usual cache; the CUDA ones to a fresh cache of their own, so that
    # only what this run builds is packed
    os.environ.setdefault("WARP_CACHE_PATH", str(ROOT / ".cache" / "warp"))
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    caps = tuple(int(r) for r in args.tiled_max_registers.split(",") if r)
    cuda_cache = Path(tempfile.mkdtemp(prefix="cuda-kernels-"))
    try:
        rows = build_while_recording(args.arch, cuda_cache, args.num_envs, args.steps, caps)
        packed = pack(cuda_cache, Path(args.out) / "kernels.tar.gz", args.arch, args.max_mb, wp.config.version)
    finally:
        shutil.rmtree(cuda_cache)
    parts = split_for_carry(Path(packed["file"]), Path(args.out), args.parts, args.max_part_mb)
    json.dump({"arch": f"sm_{args.arch}", "warp": wp.__version__, "modules": rows, "packed": packed,
               "parts": parts}, sys.stdout, indent=2)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()

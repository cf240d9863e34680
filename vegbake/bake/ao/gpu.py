"""The AO bake's rays on a GPU: a BVH built in numpy (:mod:`.bvh`), traversed in WGSL (``trace.wgsl``).

``AOOptions.device`` (``--ao-device``): "cpu" casts with Embree (:mod:`.fast` or
embreex); "gpu" with this module, on the process's wgpu device (a software
adapter such as lavapipe works, slowly: the tests run it there for correctness);
"auto" takes the GPU only where a hardware adapter exists (a render
node or an NVIDIA device file is looked for first, so a machine without one
pays nothing).  Same estimator as the compiled CPU path: the per-point numbers
come from :func:`~vegbake.bake.ao.fast.prepare` (the same generator draws),
later roulette draws from a counter-based hash on the GPU, so CPU and GPU agree
within Monte Carlo noise, not bit for bit (tests/test_ao_gpu.py).  The counts are
integer atomics, so a bake is deterministic on one device.
"""

from __future__ import annotations

import glob
import os
import threading
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from ...errors import OptionsError
from .bvh import build_bvh
from .fast import MODES, prepare

__all__ = ["DEVICES", "GPUScene", "gpu_scene", "cast_counts", "resolve_device", "hardware_gpu_present",
           "CHUNK_RAYS"]

STAGE = "ao"

#: Values of ``AOOptions.device`` / ``--ao-device``.
DEVICES = ("auto", "cpu", "gpu")

#: Rays per GPU dispatch (a chunk of whole points).
CHUNK_RAYS = 1 << 20

_WGSL = Path(__file__).with_name("trace.wgsl")
_LOCK = threading.Lock()


def hardware_gpu_present() -> bool:
    """Whether the machine shows a GPU device node (DRM render node or NVIDIA); cheap, no driver loaded."""
    return bool(glob.glob("/dev/dri/renderD*") or glob.glob("/dev/nvidia[0-9]*"))


@lru_cache(maxsize=1)
def _adapter_info() -> dict | None:
    try:
        from ...viewer.gpu import get_device

        dev = get_device()
    except Exception:  # noqa: BLE001 - any failure to get a device means "no GPU"
        return None
    info = getattr(dev, "adapter", None)
    info = getattr(info, "info", None) or getattr(dev, "adapter_info", None) or {}
    return dict(info)


def resolve_device(device: str, sampling: str) -> str:
    """"cpu" or "gpu" for an ``AOOptions.device`` value.

    "gpu" needs a wgpu adapter (any, software included) and a shifted sample set;
    "auto" is "gpu" only with a hardware adapter (not a CPU one such as lavapipe).
    """
    from .sampling import SHIFTED_METHODS

    if device not in DEVICES:
        raise OptionsError(f"ao device {device!r} is invalid, it must be one of "
                           + ", ".join(repr(d) for d in DEVICES), stage=STAGE)
    if device == "cpu":
        return "cpu"
    if device == "auto":
        if sampling not in SHIFTED_METHODS or not hardware_gpu_present():
            return "cpu"
        info = _adapter_info()
        if not info or str(info.get("adapter_type", "")).lower() in ("cpu", "unknown"):
            return "cpu"
        return "gpu"
    if sampling not in SHIFTED_METHODS:
        raise OptionsError(f"--ao-device gpu casts the shifted sample sets only, not {sampling!r}", stage=STAGE,
                           fix="use sampling " + ", ".join(SHIFTED_METHODS) + " or --ao-device cpu")
    try:
        import wgpu  # noqa: F401
    except ImportError:
        raise OptionsError("--ao-device gpu needs wgpu, which is not installed", stage=STAGE,
                           fix="pip install 'vegbake[viewer]', or use --ao-device cpu or auto") from None
    if _adapter_info() is None:
        raise OptionsError("--ao-device gpu: no GPU adapter (wgpu found none)", stage=STAGE,
                           fix="install a Vulkan driver (mesa-vulkan-drivers), or use --ao-device cpu or auto")
    return "gpu"


@dataclass(eq=False)
class GPUScene:
    """The tree's BVH in GPU buffers and the compiled pipeline.

    Attributes
    ----------
    device : wgpu.GPUDevice
    nodes, tris : wgpu.GPUBuffer
        Two ``vec4f`` per node; three per triangle (``v0`` with the primitive
        index in ``w``, the edges ``v1 - v0`` and ``v2 - v0``).
    pipeline : wgpu.GPUComputePipeline
    n_nodes, n_tris, depth : int
    """

    device: object
    nodes: object
    tris: object
    pipeline: object
    n_nodes: int
    n_tris: int
    depth: int


def gpu_scene(vertices: np.ndarray, faces: np.ndarray) -> GPUScene:
    """Build the BVH of ``faces`` (m, 3) over ``vertices`` (v, 3) and upload it.

    Primitive ``i`` keeps its index (bark first, leaves after, as in :class:`~.scene.AOScene`).
    """
    import wgpu

    from ...viewer.gpu import get_device

    dev = get_device()
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    bvh = build_bvh(v, f)
    if bvh.depth + 1 > 64:
        raise OptionsError(f"the BVH is {bvh.depth} levels deep, over the GPU stack's 64", stage=STAGE)
    tri = v[f[bvh.order]]  # (m, 3, 3) in leaf order
    packed = np.zeros((len(tri), 3, 4), np.float32)
    packed[:, 0, :3] = tri[:, 0]
    packed[:, 0, 3] = bvh.order.astype(np.uint32).view(np.float32)
    packed[:, 1, :3] = tri[:, 1] - tri[:, 0]
    packed[:, 2, :3] = tri[:, 2] - tri[:, 0]
    usage = wgpu.BufferUsage.STORAGE
    nodes = dev.create_buffer_with_data(data=bvh.packed_nodes().tobytes(), usage=usage)
    tris = dev.create_buffer_with_data(data=packed.tobytes(), usage=usage)
    module = dev.create_shader_module(code=_WGSL.read_text())
    pipeline = dev.create_compute_pipeline(layout="auto", compute={"module": module, "entry_point": "main"})
    return GPUScene(dev, nodes, tris, pipeline, len(bvh.lo), len(tri), bvh.depth)


def cast_counts(scene: GPUScene, origins: np.ndarray, axes: np.ndarray, rays: int, sampling: str,
                rng: np.random.Generator, *, n_bark: int, max_distance: float, bias: float, tau: float, mode: str,
                max_layers: int, roulette_step: float | None, rows: int) -> tuple[np.ndarray, int]:
    """As :func:`~vegbake.bake.ao.fast.cast_counts`, on the GPU.

    Returns
    -------
    counts : (p, rows) int64
    queries : int
        Rays cast (the GPU does not count the leaf-layer queries; each ray is one).
    """
    import wgpu

    assert max_layers <= rows - 2
    u0, cb, sb, frames, vshift, rshift, seed = prepare(origins, axes, rays, sampling, rng, mode, roulette_step)
    p = len(origins)
    pts = np.zeros((p, 4, 4), np.float32)
    pts[:, 0, :3] = origins
    pts[:, 0, 3] = vshift
    pts[:, 1, :3] = frames[:, 0:3]
    pts[:, 1, 3] = 0.0 if rshift is None else (rshift - np.floor(rshift)).astype(np.float32)
    pts[:, 2, :3] = frames[:, 3:6]
    pts[:, 3, :3] = frames[:, 6:9]
    base = np.zeros((int(rays), 4), np.float32)
    base[:, 0], base[:, 1], base[:, 2] = u0, cb, sb
    params = np.zeros(16, np.uint32)
    params[:8] = [p, rays, n_bark, MODES[mode], max_layers, rows, seed & 0xFFFFFFFF, (seed >> 32) & 0xFFFFFFFF]
    params[8:12] = np.array([tau, max_distance, bias, roulette_step or 0.0], np.float32).view(np.uint32)
    params[12:14] = [rshift is not None, rows]
    total = p * int(rays)
    groups = -(-total // 64)
    gx, gy = min(groups, 65535), -(-groups // 65535)
    dev = scene.device
    with _LOCK:
        S = wgpu.BufferUsage
        ub = dev.create_buffer_with_data(data=params.tobytes(), usage=S.UNIFORM)
        pb = dev.create_buffer_with_data(data=pts.tobytes(), usage=S.STORAGE)
        bb = dev.create_buffer_with_data(data=base.tobytes(), usage=S.STORAGE)
        cbuf = dev.create_buffer(size=max(16, p * rows * 4), usage=S.STORAGE | S.COPY_SRC | S.COPY_DST)
        group = dev.create_bind_group(layout=scene.pipeline.get_bind_group_layout(0), entries=[
            {"binding": 0, "resource": {"buffer": ub, "offset": 0, "size": ub.size}},
            {"binding": 1, "resource": {"buffer": scene.nodes, "offset": 0, "size": scene.nodes.size}},
            {"binding": 2, "resource": {"buffer": scene.tris, "offset": 0, "size": scene.tris.size}},
            {"binding": 3, "resource": {"buffer": pb, "offset": 0, "size": pb.size}},
            {"binding": 4, "resource": {"buffer": bb, "offset": 0, "size": bb.size}},
            {"binding": 5, "resource": {"buffer": cbuf, "offset": 0, "size": cbuf.size}}])
        enc = dev.create_command_encoder()
        cp = enc.begin_compute_pass()
        cp.set_pipeline(scene.pipeline)
        cp.set_bind_group(0, group)
        cp.dispatch_workgroups(gx, gy, 1)
        cp.end()
        dev.queue.submit([enc.finish()])
        data = dev.queue.read_buffer(cbuf)
    counts = np.frombuffer(data, np.uint32, count=p * rows).reshape(p, rows).astype(np.int64)
    return counts, total

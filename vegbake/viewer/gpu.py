"""GPU plumbing shared by the viewer, the tests and the benchmark (wgpu-py).

* :func:`get_device` -- one device per process (software adapters are fine);
* :func:`pack_wind_uniform` -- the ``WindParams`` uniform block of ``wind.wgsl``/``wind.glsl``;
* :class:`WindData` -- branch table storage buffer, noise texture and the uniform buffer;
* :class:`WindAnimator` -- the compute animation pass (WGSL, or GLSL compiled to SPIR-V).

The device is passed in everywhere (no global state beyond the cached default device).
"""

from __future__ import annotations

import functools
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import shaders
from ..errors import GPUUnavailableError

__all__ = ["get_device", "pack_wind_uniform", "WindData", "WindAnimator", "compile_glsl",
           "REST_STRIDE", "ANIMATED_STRIDE", "UNIFORM_SIZE", "pack_rest_vertices", "read_buffer"]

REST_STRIDE = 144       # bytes per RestVertex (9 x vec4f)
ANIMATED_STRIDE = 64    # bytes per AnimatedVertex (4 x vec4f: position, normal, tangent, previous)
UNIFORM_SIZE = 160      # bytes of the WindParams uniform block (10 x vec4)

_DEVICE = None


def _private_runtime_dir() -> None:
    """Give the Vulkan drivers an XDG_RUNTIME_DIR when there is none (a server, a container,
    ssh): Mesa probes Wayland while enumerating adapters, and libwayland printed "error:
    XDG_RUNTIME_DIR is invalid or not set in the environment." once per device, also for
    offscreen work (``build --impostor``, ``view --screenshot``).  The directory is private
    (mode 0700, as the XDG spec asks), empty (no display server: nothing is connected to)
    and removed at exit."""
    cur = os.environ.get("XDG_RUNTIME_DIR")
    if cur and os.path.isdir(cur) and os.access(cur, os.W_OK):
        return
    import atexit
    import shutil
    import tempfile

    path = tempfile.mkdtemp(prefix="vegbake-runtime-")
    os.environ["XDG_RUNTIME_DIR"] = path
    atexit.register(shutil.rmtree, path, True)


def get_device():
    """The process's wgpu device (high-performance adapter; lavapipe works)."""
    global _DEVICE
    if _DEVICE is None:
        try:
            import wgpu
        except ImportError as exc:  # pragma: no cover
            raise GPUUnavailableError("wgpu is not installed", stage="viewer",
                                      fix="pip install 'vegbake[viewer]'") from exc
        _private_runtime_dir()
        from .ffi_types import speed_up_wgpu

        speed_up_wgpu()         # `vegbake view --screenshot` 2.82 -> 1.96 s (ffi_types.py)
        adapter = wgpu.gpu.request_adapter_sync(power_preference="high-performance")
        if adapter is None:
            raise GPUUnavailableError("no GPU adapter found", stage="viewer",
                                      fix="install a Vulkan driver (mesa-vulkan-drivers)")
        limits = {}
        want = {"max-storage-buffers-per-shader-stage": 8,
                "max-texture-dimension-2d": 8192}
        for k, v in want.items():
            have = adapter.limits.get(k)
            if have is not None:
                limits[k] = min(v, have) if k != "max-texture-dimension-2d" else have
        _DEVICE = adapter.request_device_sync(required_limits=limits)
    return _DEVICE


def pack_wind_uniform(params: dict, *, time: float, levels: int, noise_size: int,
                      strength_scale: float = 1.0, previous_time: float | None = None) -> bytes:
    """The 160-byte ``WindParams`` uniform block (docs/wind.md, "Time that runs for hours").

    The noise phases (``clock``) are computed here in float64, ``fract(t_w f)`` with
    ``t_w = t mod period``, so the float32 shaders never see a large time.

    Parameters
    ----------
    params : dict
        The glTF extension's ``parameters`` (camelCase, absolute units).
    time : float
        Seconds.
    levels, noise_size : int
    strength_scale : float
        Multiplies ``strength`` (0 turns the wind off).
    previous_time : float, optional
        The previous frame's time for motion vectors (default: ``time``, no motion).
    """
    from ..wind.animate import clocks
    from ..wind.params import WindParams, wrap_time

    p = WindParams.from_extension(params)
    prev = time if previous_time is None else previous_time
    w = np.asarray(params["windDirection"], np.float64)
    f = np.zeros(40, np.float32)
    f[0:3] = w
    f[3] = float(params["strength"]) * strength_scale
    f[4:8] = params["amplitude"]
    f[12:16] = params["bend"]
    f[16:20] = [params["push"], params["leafTurn"], params["gust"], params["flutter"]]
    f[28:32] = params.get("levelLength", (0.0, 0.0, 0.0, 0.0))
    for t, clock, rates in ((time, slice(8, 12), slice(20, 24)),
                            (prev, slice(32, 36), slice(36, 40))):
        level, flutter, gust = clocks(p, t)
        f[clock] = level
        f[rates] = [flutter, gust, params["gustScale"], float(wrap_time(t, p.period))]
    u = np.array([levels, noise_size, 0, 0], np.uint32)
    return f[:24].tobytes() + u.tobytes() + f[28:].tobytes()


def read_buffer(device, buffer, size: int) -> bytes:
    """Copy ``size`` bytes of a GPU buffer back to the host."""
    import wgpu

    staging = device.create_buffer(size=size, usage=wgpu.BufferUsage.COPY_DST
                                   | wgpu.BufferUsage.MAP_READ)
    enc = device.create_command_encoder()
    enc.copy_buffer_to_buffer(buffer, 0, staging, 0, size)
    device.queue.submit([enc.finish()])
    staging.map_sync(wgpu.MapMode.READ)
    data = bytes(staging.read_mapped())
    staging.unmap()
    staging.destroy()
    return data


def pack_rest_vertices(positions, normals, weights, rows, tangents=None, pivots=None,
                       curve=None) -> bytes:
    """Interleave per-vertex inputs into the ``RestVertex`` records (144 bytes each).

    ``curve``: (n, 3, 4) curve offsets as the columns of the shaders' mat3x4 (x, y, z of every
    level), or None (straight: zeros)."""
    n = len(positions)
    rec = np.zeros((n, 9, 4), np.float32)
    rec[:, 0, :3] = positions
    rec[:, 0, 3] = 1.0
    rec[:, 1, :3] = normals
    if tangents is not None:
        t = np.asarray(tangents, np.float32)
        rec[:, 2, : t.shape[1]] = t
    else:
        rec[:, 2] = (1, 0, 0, 1)
    rec[:, 3] = weights
    rec[:, 4] = rows
    if pivots is not None:
        rec[:, 5] = pivots
    if curve is not None:
        rec[:, 6:9] = curve
    return rec.tobytes()


@functools.lru_cache(maxsize=64)
def compile_glsl(source: str, stage: str) -> bytes:
    """Compile GLSL 4.50 to SPIR-V with glslangValidator (``stage``: comp, vert or frag).

    The same source and stage compile once per process (the SPIR-V kept, a failure not):
    every renderer and wind animator of a GLSL path used to start glslangValidator again
    for the same shader, about 0.17 s a start (80 starts were 14 s of one test)."""
    exe = shutil.which("glslangValidator")
    if exe is None:
        raise GPUUnavailableError("glslangValidator is not installed", stage="shaders",
                                  fix="apt-get install glslang-tools")
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / f"shader.{stage}"
        out = Path(tmp) / "shader.spv"
        src.write_text(source, encoding="utf-8")
        proc = subprocess.run([exe, "-V", "--target-env", "vulkan1.1", str(src), "-o", str(out)],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise shaders.ShaderError(f"glslangValidator failed on a {stage} shader:\n"
                                      f"{proc.stdout}{proc.stderr}")
        return out.read_bytes()


@dataclass
class WindData:
    """GPU copies of the wind extension: uniform, branch table and noise texture."""

    uniform: object
    branches: object
    noise: object
    noise_view: object
    levels: int
    noise_size: int
    params: dict

    @classmethod
    def create(cls, device, *, branch_table: np.ndarray, noise: np.ndarray, params: dict,
               levels: int) -> "WindData":
        """``branch_table``: (rows*4, 4) float texels; ``noise``: (S, S, 3) values in [-1, 1]."""
        import wgpu

        table = np.ascontiguousarray(branch_table, np.float32).reshape(-1, 4)
        if len(table) == 0:
            table = np.zeros((4, 4), np.float32)
            table[0] = (0, 0, 0, 1)
        branches = device.create_buffer_with_data(data=table.tobytes(),
                                                  usage=wgpu.BufferUsage.STORAGE)
        s = int(noise.shape[0])
        rgba = np.zeros((s, s, 4), np.float32)
        rgba[..., :3] = noise[..., :3]
        tex = device.create_texture(size=(s, s, 1), format=wgpu.TextureFormat.rgba32float,
                                    usage=wgpu.TextureUsage.TEXTURE_BINDING
                                    | wgpu.TextureUsage.COPY_DST)
        device.queue.write_texture({"texture": tex}, rgba.tobytes(),
                                   {"bytes_per_row": s * 16, "rows_per_image": s}, (s, s, 1))
        uniform = device.create_buffer(size=UNIFORM_SIZE, usage=wgpu.BufferUsage.UNIFORM
                                       | wgpu.BufferUsage.COPY_DST)
        data = cls(uniform, branches, tex, tex.create_view(), int(levels), s, dict(params))
        data.update(device, time=0.0)
        return data

    def update(self, device, *, time: float, strength_scale: float = 1.0, params=None,
               previous_time: float | None = None):
        """Upload the uniform for ``time`` (and ``previous_time`` for motion vectors)."""
        if params is not None:
            self.params = dict(params)
        device.queue.write_buffer(self.uniform, 0, pack_wind_uniform(
            self.params, time=time, levels=self.levels, noise_size=self.noise_size,
            strength_scale=strength_scale, previous_time=previous_time))

    @staticmethod
    def layout_entries(visibility, *, spirv: bool = False):
        """Bind-group layout entries 0-2.  ``spirv``: naga's SPIR-V front end drops the
        ``readonly`` of GLSL buffer blocks, so the layout must then say read-write storage."""
        import wgpu

        ro = wgpu.BufferBindingType.storage if spirv else wgpu.BufferBindingType.read_only_storage
        return [
            {"binding": 0, "visibility": visibility,
             "buffer": {"type": wgpu.BufferBindingType.uniform}},
            {"binding": 1, "visibility": visibility,
             "buffer": {"type": ro}},
            {"binding": 2, "visibility": visibility,
             "texture": {"sample_type": wgpu.TextureSampleType.unfilterable_float,
                         "view_dimension": "2d"}},
        ]

    def bind_entries(self):
        return [
            {"binding": 0, "resource": {"buffer": self.uniform}},
            {"binding": 1, "resource": {"buffer": self.branches}},
            {"binding": 2, "resource": self.noise_view},
        ]


class WindAnimator:
    """The compute animation pass for one primitive kind (bark or leaves).

    Parameters
    ----------
    device
    leaves : bool
        Run ``cs_leaves`` (True) or ``cs_bark``.
    language : {"wgsl", "glsl"}
        WGSL straight into wgpu, or GLSL compiled to SPIR-V by glslangValidator.
    motion : bool
        Also evaluate the wind at the previous frame's clock (``AnimatedVertex.previous``,
        motion vectors); False copies the current position there (one evaluation).
    source : str, optional
        WGSL of another animation pass with the same bindings (the benchmark's first version).
    """

    def __init__(self, device, *, leaves: bool, language: str = "wgsl", motion: bool = True,
                 source: str | None = None):
        import wgpu

        self.device = device
        self.leaves = leaves
        wg = shaders.DEFAULTS["WORKGROUP_SIZE"]
        self.workgroup = wg
        mv = int(bool(motion))
        if source is not None:                      # a WGSL animation pass of the caller's
            code = shaders.expand(source, "wgsl", WIND_GROUP=0, MOTION_VECTORS=mv)
            module = device.create_shader_module(label="animate.comp", code=code)
            entry = "cs_leaves" if leaves else "cs_bark"
        elif language == "wgsl":
            code = shaders.load("animate.comp.wgsl", "wgsl", WIND_GROUP=0, MOTION_VECTORS=mv)
            module = device.create_shader_module(label="animate.comp", code=code)
            entry = "cs_leaves" if leaves else "cs_bark"
        elif language == "glsl":
            code = shaders.load("animate.comp", "glsl", WIND_GROUP=0, LEAVES=int(leaves),
                                MOTION_VECTORS=mv)
            module = device.create_shader_module(label="animate.comp",
                                                 code=compile_glsl(code, "comp"))
            entry = "main"
        else:
            raise shaders.ShaderError(f"language {language!r} is invalid, it must be one of "
                                      f"{shaders.LANGUAGES}")
        vis = wgpu.ShaderStage.COMPUTE
        spirv = language == "glsl"
        entries = WindData.layout_entries(vis, spirv=spirv) + [
            {"binding": 3, "visibility": vis,
             "buffer": {"type": wgpu.BufferBindingType.storage if spirv
                        else wgpu.BufferBindingType.read_only_storage}},
            {"binding": 4, "visibility": vis,
             "buffer": {"type": wgpu.BufferBindingType.storage}},
        ]
        self.layout = device.create_bind_group_layout(entries=entries)
        self.pipeline = device.create_compute_pipeline(
            layout=device.create_pipeline_layout(bind_group_layouts=[self.layout]),
            compute={"module": module, "entry_point": entry})

    def bind(self, wind: WindData, rest, animated):
        return self.device.create_bind_group(layout=self.layout, entries=wind.bind_entries() + [
            {"binding": 3, "resource": {"buffer": rest}},
            {"binding": 4, "resource": {"buffer": animated}},
        ])

    def encode(self, encoder, bind_group, n_vertices: int):
        cp = encoder.begin_compute_pass()
        cp.set_pipeline(self.pipeline)
        cp.set_bind_group(0, bind_group)
        cp.dispatch_workgroups((n_vertices + self.workgroup - 1) // self.workgroup)
        cp.end()

    def run(self, wind: WindData, rest_bytes: bytes) -> np.ndarray:
        """Animate once and read back: (n, 4, 4) float32 (position, normal, tangent, previous)."""
        import wgpu

        n = len(rest_bytes) // REST_STRIDE
        rest = self.device.create_buffer_with_data(data=rest_bytes,
                                                   usage=wgpu.BufferUsage.STORAGE)
        out = self.device.create_buffer(size=max(n, 1) * ANIMATED_STRIDE,
                                        usage=wgpu.BufferUsage.STORAGE
                                        | wgpu.BufferUsage.COPY_SRC)
        enc = self.device.create_command_encoder()
        self.encode(enc, self.bind(wind, rest, out), n)
        self.device.queue.submit([enc.finish()])
        data = read_buffer(self.device, out, n * ANIMATED_STRIDE)
        return np.frombuffer(data, np.float32).reshape(n, 4, 4)

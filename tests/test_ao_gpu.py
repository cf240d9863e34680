"""The AO bake's GPU path (vegbake/bake/ao/gpu.py, bvh.py, trace.wgsl) on whatever adapter wgpu finds.

In CI that is lavapipe (VEGBAKE_REQUIRE_GPU=1: no adapter fails instead of skipping):
these are correctness runs on small scenes, never timings.  The GPU must give the
CPU estimator's values within its Monte Carlo noise: the analytic cones and leaf
stacks, and on a tree the same error against a 4096-ray reference.
"""

from __future__ import annotations

import numpy as np
import pytest

from vegbake.bake import ao
from vegbake.bake.ao import gpu
from vegbake.bake.ao.bvh import build_bvh
from vegbake.errors import OptionsError
from vegbake.pipeline import Context

from gpu_util import requires_gpu
from test_ao import GREY, UP, disc, mc_sigma, merge, receiver


def test_bvh_holds_every_triangle_in_its_boxes():
    """Every triangle sits in exactly one leaf, inside that leaf's box and every ancestor's."""
    rng = np.random.default_rng(0)
    v = rng.normal(size=(3000, 3))
    f = rng.integers(0, 3000, (5001, 3))
    b = build_bvh(v, f)
    leaf = b.count > 0
    assert b.count.sum() == 5001 and np.array_equal(np.sort(b.order), np.arange(5001))
    assert b.count.max() <= 4
    tri = v[f]
    parent = np.full(len(b.lo), -1)
    inner = np.flatnonzero(~leaf)
    parent[b.first[inner]] = inner
    parent[b.first[inner] + 1] = inner
    for n in np.flatnonzero(leaf):
        t = tri[b.order[b.first[n]:b.first[n] + b.count[n]]]
        node = n
        while node >= 0:
            assert (t.min(axis=(0, 1)) >= b.lo[node]).all() and (t.max(axis=(0, 1)) <= b.hi[node]).all()
            node = parent[node]
    assert b.depth == int(np.ceil(np.log2(5001 / 4))) + 1


def test_devices_resolve():
    """cpu is cpu; auto without a hardware adapter is cpu; gpu with an unshifted set is an error."""
    assert gpu.resolve_device("cpu", "lattice") == "cpu"
    if not gpu.hardware_gpu_present():
        assert gpu.resolve_device("auto", "lattice") == "cpu"
    with pytest.raises(OptionsError, match="shifted"):
        gpu.resolve_device("gpu", "sobol-owen")
    with pytest.raises(OptionsError, match="device"):
        ao.AOOptions(device="tpu")


def test_gpu_without_wgpu_is_a_one_line_error(monkeypatch):
    """--ao-device gpu where wgpu is not installed names the package to install; auto falls back."""
    import builtins

    real = builtins.__import__

    def no_wgpu(name, *a, **k):
        if name == "wgpu" or name.startswith("wgpu."):
            raise ImportError("No module named 'wgpu'")
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_wgpu)
    with pytest.raises(OptionsError, match="vegbake\\[viewer\\]"):
        gpu.resolve_device("gpu", "lattice")


def _cast(trunk, leaves, device, *, tau, mode, rays=4096, n=8):
    scene = ao.build_scene(trunk, leaves, device=device)
    assert (scene.gpu is not None) == (device == "gpu")
    o, a = np.zeros((n, 3)), np.tile(UP, (n, 1))
    o[:, 0] = np.linspace(0, 1e-4, n)
    o[:, 1] = 1e-6
    return ao.accessibility(scene, o, a, rays=rays, sampling="lattice", rng=np.random.default_rng(0),
                            max_distance=10.0, bias=1e-6, transmit=ao.leaf_hit_transmittance(tau, GREY),
                            mode=mode, min_throughput=0.0)


@requires_gpu()
@pytest.mark.parametrize("t0_deg,tau,mode", [(30.0, 0.0, "stochastic"), (60.0, 0.3, "stochastic"),
                                              (45.0, 0.7, "product")])
def test_gpu_cone_oracle(t0_deg, tau, mode):
    """A disc subtending t0 leaves 1 - (1 - tau) sin^2 t0, on the GPU as on the CPU."""
    t0 = np.radians(t0_deg)
    cap = disc(1.0, np.tan(t0))
    trunk, leaves = (merge(receiver(), cap), None) if tau == 0.0 else (receiver(), cap)
    v, _, q, n = _cast(trunk, leaves, "gpu", tau=tau, mode=mode)
    s = np.sin(t0) ** 2
    tol = 4 * (1 - tau) * mc_sigma(s, 4096) + 4 * np.sqrt(tau * (1 - tau) * s / 4096) + 1e-3
    assert np.abs(v - ao.cone_accessibility(t0, tau)).max() <= tol
    assert np.all(n == 4096) and q == 8 * 4096


@requires_gpu()
def test_gpu_two_layers_and_max_layers():
    """Two stacked translucent discs pass tau^2; with max_layers=1 the doubly covered cone is blocked."""
    t0, tau = np.radians(50.0), 0.5
    two = merge(disc(1.0, np.tan(t0)), disc(2.0, 2 * np.tan(t0)))
    s2 = np.sin(t0) ** 2
    for mode in ("stochastic", "product"):
        v = _cast(receiver(), two, "gpu", tau=tau, mode=mode)[0]
        sigma = np.sqrt(s2 * (1 - s2) / 4096)
        assert np.abs(v - ao.cone_accessibility(t0, tau * tau)).max() < 5 * sigma + 4 * np.sqrt(tau * tau / 4096)
    scene = ao.build_scene(receiver(), two, device="gpu")
    o, a = np.zeros((4, 3)), np.tile(UP, (4, 1))
    o[:, 1] = 1e-6
    v1 = ao.accessibility(scene, o, a, rays=2048, sampling="lattice", rng=np.random.default_rng(1),
                          max_distance=10.0, bias=1e-6, transmit=ao.leaf_hit_transmittance(1.0, GREY),
                          mode="product", min_throughput=0.0, max_layers=1)[0]
    assert np.abs(v1 - (1 - s2)).max() < 0.02


@pytest.fixture(scope="module")
def small_tree():
    from vegbake.examples import generate

    ex = generate("small", seed=0)
    return ex.trunk, ex.leaves


@requires_gpu()
def test_gpu_equals_cpu_on_a_tree_within_noise(small_tree):
    """A tree: the GPU bake's error against a 4096-ray reference is the CPU's; no bias between them;
    two GPU bakes with one seed are byte-identical."""
    trunk, leaves = small_tree
    opt = ao.AOOptions(rays=64)
    max_distance, bias = ao.ray_lengths(trunk, leaves, opt)
    origins, axes = ao.sample_points(trunk, leaves, bias)
    sub = np.sort(np.random.default_rng(5).choice(len(origins), 800, replace=False))
    ref = ao.accessibility(ao.build_scene(trunk, leaves), origins[sub], axes[sub], rays=4096, sampling="lattice",
                           rng=np.random.default_rng(9), max_distance=max_distance, bias=bias,
                           transmit=ao.leaf_hit_transmittance(ao.DEFAULT_LEAF_TRANSMITTANCE))[0]
    err, mean, first = {}, {}, None
    for device in ("cpu", "gpu"):
        runs = []
        for seed in (1, 2):
            r = ao.bake_ao(trunk, leaves, ao.AOOptions(rays=64, device=device), Context(seed=seed, progress=False))
            runs.append(np.concatenate([r.trunk, r.leaves_front, r.leaves_back]).astype(np.float64))
            if device == "gpu" and seed == 1:
                first = r
        err[device] = np.mean([np.sqrt(np.mean((v[sub] - ref) ** 2)) for v in runs])
        mean[device] = np.mean(runs)
    assert 0.85 < err["gpu"] / err["cpu"] < 1.18, err
    assert abs(mean["gpu"] - mean["cpu"]) < 0.1 * err["cpu"], mean
    again = ao.bake_ao(trunk, leaves, ao.AOOptions(rays=64, device="gpu"), Context(seed=1, progress=False))
    assert again.trunk.tobytes() == first.trunk.tobytes()
    assert again.leaves_back.tobytes() == first.leaves_back.tobytes()


@requires_gpu()
def test_cli_ao_device(tmp_path):
    """`vegbake build --ao-device gpu` bakes on the GPU (the log says so), `cpu` on Embree; the two
    GLBs differ (another estimator's draws); an unknown device is a one-line usage error."""
    import json

    from clirun import run_cli

    obj = tmp_path / "small.obj"
    assert run_cli(["example", str(obj), "--preset", "small", "-q"])[0] == 0
    data = {}
    for device in ("gpu", "cpu"):
        out = tmp_path / f"{device}.glb"
        code, stdout, err = run_cli(["build", str(obj), "-o", str(out), "--no-hl2", "--ao-rays", "32",
                                     "--ao-device", device, "--json", "-vv"])
        assert code == 0, err
        assert f"on the {device.upper()}" in err
        rep = json.loads(stdout)
        assert rep["counts"]["ao_rays_per_point"] == 32
        data[device] = out.read_bytes()
    assert data["gpu"] != data["cpu"]
    code, _, err = run_cli(["build", str(obj), "-o", str(tmp_path / "x.glb"), "--ao-device", "tpu"])
    assert code == 2 and "tpu" in err and "Traceback" not in err



def test_the_default_device_is_the_cpu_everywhere(monkeypatch):
    """CPU and GPU agree within noise, not bit for bit: the default must not depend on the
    machine (a hardware GPU present or not), in the options, the API and the CLI."""
    import inspect

    from vegbake.bake.ao import gpu
    from vegbake.bake.stages import BakeOptions
    from clirun import run_cli
    from vegbake.cli.buildopts import job_from_options

    assert ao.AOOptions().device == "cpu"
    assert BakeOptions().ao_device == "cpu"
    assert inspect.signature(job_from_options).parameters["ao_device"].default == "cpu"
    monkeypatch.setattr(gpu, "hardware_gpu_present", lambda: True)
    assert gpu.resolve_device(ao.AOOptions().device, "lattice") == "cpu"
    code, out, _ = run_cli(["build", "--help"])
    assert code == 0 and "[default: cpu]" in " ".join(out.split())

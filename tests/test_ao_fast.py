"""The compiled AO casting path (vegbake/bake/ao/_embree3.c) against the embreex path and the oracles.

tests/test_ao.py runs through whichever path is in use (the compiled one where it was
built); here both run side by side: the analytic cones, the leaf layers, agreement of
the two on a tree within Monte Carlo noise, thread-count independence, and the
``VEGBAKE_AO_BACKEND`` switch with its fallback.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from vegbake.bake import ao
from vegbake.bake.ao import fast
from vegbake.errors import OptionsError
from vegbake.pipeline import Context

from test_ao import GREY, UP, disc, mc_sigma, merge, point_accessibility, receiver

REQUIRE = os.environ.get("VEGBAKE_REQUIRE_AO_EXT") == "1"
needs_ext = pytest.mark.skipif(not fast.available() and not REQUIRE,
                               reason="the compiled AO path was not built (setup.py needs gcc and libembree-dev)")
BACKENDS = [pytest.param("embree3", marks=needs_ext), "embreex"]


def test_extension_built_where_required():
    """CI (VEGBAKE_REQUIRE_AO_EXT=1, .ci/run) must have built the extension: no silent fallback there."""
    if not REQUIRE:
        pytest.skip("VEGBAKE_REQUIRE_AO_EXT is not set")
    assert fast.available(), "vegbake.bake.ao._embree3 did not import: pip did not build it"


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("t0_deg,tau,mode", [(30.0, 0.0, "stochastic"), (60.0, 0.3, "stochastic"),
                                              (45.0, 0.7, "product"), (75.0, 0.3, "product")])
def test_cone_oracle(backend, t0_deg, tau, mode, monkeypatch):
    """A point under a disc subtending t0 sees 1 - (1 - tau) sin^2 t0 on either path."""
    monkeypatch.setenv("VEGBAKE_AO_BACKEND", backend)
    t0 = np.radians(t0_deg)
    cap = disc(1.0, np.tan(t0))
    trunk, leaves = (merge(receiver(), cap), None) if tau == 0.0 else (receiver(), cap)
    values, _ = point_accessibility(trunk, leaves, rays=4096, tau=tau, mode=mode, n_points=8)
    s = np.sin(t0) ** 2
    tol = 4 * (1 - tau) * mc_sigma(s, 4096) + 4 * np.sqrt(tau * (1 - tau) * s / 4096) + 1e-3
    assert np.abs(values - ao.cone_accessibility(t0, tau)).max() <= tol


@pytest.mark.parametrize("backend", BACKENDS)
def test_two_layers_and_queries(backend, monkeypatch):
    """Two stacked translucent discs: tau^2 through both.  Queries: embreex restarts a ray at each leaf
    (roulette 1 + s (tau + tau^2) per ray, product 1 + 2 s); the compiled path passes the leaves inside
    one occlusion query (its filter), one per ray."""
    monkeypatch.setenv("VEGBAKE_AO_BACKEND", backend)
    t0, tau = np.radians(50.0), 0.5
    scene = ao.build_scene(receiver(), merge(disc(1.0, np.tan(t0)), disc(2.0, 2 * np.tan(t0))))
    assert (scene.fast is not None) == (backend == "embree3")
    o, a = np.zeros((8, 3)), np.tile(UP, (8, 1))
    o[:, 1] = 1e-6
    s2 = np.sin(t0) ** 2
    for mode, per_ray in (("product", 1 + 2 * s2), ("stochastic", 1 + s2 * (tau + tau * tau))):
        v, _, q, _ = ao.accessibility(scene, o, a, rays=4096, sampling="lattice", rng=np.random.default_rng(0),
                                      max_distance=10.0, bias=1e-6, transmit=ao.leaf_hit_transmittance(tau, GREY),
                                      mode=mode, min_throughput=0.0)
        sigma = np.sqrt(s2 * (1 - s2) / 4096)
        assert np.abs(v - ao.cone_accessibility(t0, tau * tau)).max() < 5 * sigma + 4 * np.sqrt(tau * tau / 4096)
        if backend == "embree3":
            assert q == 8 * 4096, mode
        else:
            assert q == pytest.approx(8 * 4096 * per_ray, rel=0.05), mode


@pytest.mark.parametrize("backend", BACKENDS)
def test_max_layers_blocks(backend, monkeypatch):
    """A ray that would pass more than max_layers leaves counts as blocked on either path."""
    monkeypatch.setenv("VEGBAKE_AO_BACKEND", backend)
    stack = merge(*[disc(1.0 + 0.1 * k, 10.0) for k in range(3)])  # three layers over nearly everything
    scene = ao.build_scene(receiver(), stack)
    o, a = np.zeros((4, 3)), np.tile(UP, (4, 1))
    o[:, 1] = 1e-6
    kw = dict(rays=1024, sampling="lattice", max_distance=50.0, bias=1e-6,
              transmit=ao.leaf_hit_transmittance(1.0, GREY), mode="product", min_throughput=0.0)
    v3 = ao.accessibility(scene, o, a, rng=np.random.default_rng(0), max_layers=3, **kw)[0]
    v2 = ao.accessibility(scene, o, a, rng=np.random.default_rng(0), max_layers=2, **kw)[0]
    s = np.sin(np.arctan(10.0 / 1.2)) ** 2  # the highest disc bounds the cone blocked at 2 layers
    assert v3.min() > 0.999
    assert np.abs(v2 - (1 - s)).max() < 0.02


@pytest.fixture(scope="module")
def small_tree():
    from vegbake.examples import generate

    ex = generate("small", seed=0)
    return ex.trunk, ex.leaves


@needs_ext
def test_paths_agree_on_a_tree(small_tree, monkeypatch):
    """Same estimator: on a tree, both paths sit at the same error against a 4096-ray reference
    and their difference is Monte Carlo noise (no bias)."""
    trunk, leaves = small_tree
    opt = ao.AOOptions(rays=64)
    max_distance, bias = ao.ray_lengths(trunk, leaves, opt)
    origins, axes = ao.sample_points(trunk, leaves, bias)
    sub = np.sort(np.random.default_rng(5).choice(len(origins), 800, replace=False))
    monkeypatch.setenv("VEGBAKE_AO_BACKEND", "embree3")
    ref = ao.accessibility(ao.build_scene(trunk, leaves), origins[sub], axes[sub], rays=4096, sampling="lattice",
                           rng=np.random.default_rng(9), max_distance=max_distance, bias=bias,
                           transmit=ao.leaf_hit_transmittance(ao.DEFAULT_LEAF_TRANSMITTANCE))[0]
    err, mean = {}, {}
    for backend in ("embree3", "embreex"):
        monkeypatch.setenv("VEGBAKE_AO_BACKEND", backend)
        runs = []
        for seed in (1, 2):
            r = ao.bake_ao(trunk, leaves, opt, Context(seed=seed, progress=False))
            runs.append(np.concatenate([r.trunk, r.leaves_front, r.leaves_back]).astype(np.float64))
        err[backend] = np.mean([np.sqrt(np.mean((v[sub] - ref) ** 2)) for v in runs])
        mean[backend] = np.mean(runs, axis=0)
    assert 0.8 < err["embree3"] / err["embreex"] < 1.25, err
    # the mean over all slots of both seeds: its noise is far below one bake's error
    assert abs(mean["embree3"].mean() - mean["embreex"].mean()) < 0.1 * err["embreex"], mean


@needs_ext
def test_compiled_path_thread_count_and_seed(small_tree, monkeypatch):
    """1, 2 and 3 threads give identical bytes; another seed gives other values."""
    monkeypatch.setenv("VEGBAKE_AO_BACKEND", "embree3")
    trunk, leaves = small_tree
    runs = [ao.bake_ao(trunk, leaves, ao.AOOptions(rays=24, threads=t), Context(seed=2, progress=False))
            for t in (1, 2, 3)]
    for other in runs[1:]:
        for name in ("trunk", "leaves_front", "leaves_back"):
            assert getattr(runs[0], name).tobytes() == getattr(other, name).tobytes()
    other = ao.bake_ao(trunk, leaves, ao.AOOptions(rays=24), Context(seed=3, progress=False))
    assert other.trunk.tobytes() != runs[0].trunk.tobytes()


def test_backend_switch_and_fallback(monkeypatch):
    """VEGBAKE_AO_BACKEND: embreex forces numpy + embreex; embree3 without the build is a one-line error;
    auto falls back to embreex when the extension is missing."""
    monkeypatch.setenv("VEGBAKE_AO_BACKEND", "embreex")
    assert fast.backend() == "embreex"
    assert ao.build_scene(receiver(), None).fast is None
    monkeypatch.setenv("VEGBAKE_AO_BACKEND", "nonsense")
    with pytest.raises(OptionsError, match="VEGBAKE_AO_BACKEND"):
        fast.backend()
    monkeypatch.setattr(fast, "_embree3", None)
    monkeypatch.setenv("VEGBAKE_AO_BACKEND", "embree3")
    with pytest.raises(OptionsError, match="not built"):
        fast.backend()
    monkeypatch.setenv("VEGBAKE_AO_BACKEND", "auto")
    assert fast.backend() == "embreex"
    scene = ao.build_scene(receiver(), disc(1.0, 1.0))
    assert scene.fast is None
    v, _ = point_accessibility(receiver(), disc(1.0, np.tan(np.radians(45.0))), rays=1024, tau=0.3)
    assert np.abs(v - ao.cone_accessibility(np.radians(45.0), 0.3)).max() < 0.05


def test_stamp_records_a_chosen_ao_device():
    """The build stamp keeps --ao-device where it was chosen (auto, gpu) and not at the default
    (cpu: stamps written before the option stay valid), nor with AO off."""
    from vegbake.cli.buildopts import job_from_options

    base = dict(trunk=None, leaves=None, up_axis="Y", scale=1.0, config=None, noise_size=16, no_hl2=True,
                leaf_dir=None, leaf_size=None, ao_rays=8, compact=False, seed=0)
    default = job_from_options(fmt="glb", no_ao=False, **base).options()["bake"]
    auto = job_from_options(fmt="glb", no_ao=False, ao_device="auto", **base).options()["bake"]
    gpu = job_from_options(fmt="glb", no_ao=False, ao_device="gpu", **base).options()["bake"]
    off = job_from_options(fmt="glb", no_ao=True, ao_device="gpu", **base).options()["bake"]
    assert "ao_device" not in default and auto["ao_device"] == "auto"
    assert gpu["ao_device"] == "gpu" and "ao_device" not in off

"""Issue #22's 0.5 target against physics: the brightest a backlit leaf can be over the sky.

    python bench/glow_bound.py [--tree paper|oak|ez:PRESET|FILE.glb ...]

For each tree: a leaf facing the sun squarely, in the open (no shadow), seen from behind sends
``T E_sun / pi`` through it (T its transmittance's luminance for light straight through, the
viewer's and Cycles' leaf optics), plus the sky's light through it and reflected by the side
seen.  Over the median sky luminance of bench_glow's backlit view (the sun 20 degrees up, the
camera at 1.6 m eye height) that is the most any leaf pixel can reach without light from other
leaves; the top 10 % of leaf pixels ranks the 90th percentile of T over the leaf texels.  Printed
per tree: E_sun, the sky median, T (mean and 90th percentile over the opaque texels), the bound
``T E_sun / pi / sky`` and the bound with the sky's light.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import glow_reference as ref  # noqa: E402
from bench_glow import build_tree  # noqa: E402

LUMA = np.array([0.2126, 0.7152, 0.0722])


def leaf_optics(scene):
    """(T, rho) luminance per opaque leaf texel, both sides pooled: (k,), (k,)."""
    ts, rs = [], []
    for p in scene.primitives:
        m = p.material
        if not p.is_leaves or m.hl2 is None:
            continue
        albedo = m.albedo if m.albedo is not None else np.ones((1, 1, 4), np.float32)
        for hl2, tint, alb in ((m.hl2, m.translucency, albedo[..., :3]),
                               (m.back_hl2 if m.back_hl2 is not None else m.hl2,
                                m.back_translucency if m.back_translucency is not None else m.translucency,
                                m.back_albedo if m.back_albedo is not None else albedo[..., :3])):
            tint = np.ones(hl2.shape, np.float32) if tint is None else tint
            t = ref.transmittance_map(hl2, m.hl2_scale, m.hl2_bias, tint, m.translucency_color)
            a = np.asarray(albedo, np.float64)
            opaque = (a[..., 3] * float(m.base_color[3]) >= float(m.alpha_cutoff)) if a.shape[:2] == t.shape[:2] \
                else np.ones(t.shape[:2], bool)
            alb = np.asarray(alb, np.float64)[..., :3] * np.asarray(m.base_color[:3], np.float64)
            if alb.shape[:2] != t.shape[:2]:
                alb = np.broadcast_to(alb.reshape(-1, 3).mean(axis=0), t.shape)
            ts.append(t[opaque] @ LUMA)
            rs.append(alb[opaque] @ LUMA)
    return np.concatenate(ts), np.concatenate(rs)


def bound(glb: Path) -> dict:
    from bench_glow_cycles import CAMERA_AZIMUTH, viewer
    from vegbake.viewer import sky
    from vegbake.viewer.options import IDS

    scene, r = viewer(glb, (256, 192))
    az = CAMERA_AZIMUTH + 180.0
    r.set_options(sun_azimuth=az)
    hdr = r.render(hdr=True)[..., :3].astype(np.float64)
    sky_median = float(np.median(hdr[r.ids() == IDS["sky"]] @ LUMA))
    o = r.options
    sun = sky.sun_direction(o.sun_elevation, az)
    e_sun = float(sky.sun_color(sun, o.turbidity) @ LUMA)
    ground = float(np.dot(sky.GROUND_ALBEDO, LUMA))
    fit = sky.sky_irradiance_fit(sun, o.turbidity, ground_albedo=ground)
    q = fit[4] * (2.0 / 3.0)                                           # (n . s)^2 = 1
    e_towards, e_away = fit[0] + fit[1:4] @ sun + q, fit[0] - fit[1:4] @ sun + q   # facing / away
    t, rho = leaf_optics(scene)
    t90, r90 = float(np.percentile(t, 90)), float(np.percentile(rho, 90))
    simple = t90 * e_sun / math.pi / sky_median
    full = (t90 * (e_sun + e_towards) + r90 * e_away) / math.pi / sky_median
    return {"e_sun_klx": e_sun, "sky_median": sky_median, "t_mean": float(t.mean()), "t90": t90,
            "rho90": r90, "bound_sun": simple, "bound_with_sky": full}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", action="append", default=None)
    args = ap.parse_args(argv)
    tmp = tempfile.TemporaryDirectory()
    for name in args.tree or ["paper", "oak"]:
        glb = build_tree(name, Path(tmp.name))
        b = bound(glb)
        print(f"{glb.stem:12s} E_sun {b['e_sun_klx']:.1f} klx  sky median {b['sky_median']:.2f} kcd/m2  "
              f"T mean {b['t_mean']:.3f} p90 {b['t90']:.3f}  rho p90 {b['rho90']:.3f}  "
              f"bound T E/pi/sky {b['bound_sun']:.3f}  with the sky {b['bound_with_sky']:.3f}", flush=True)


if __name__ == "__main__":
    main()

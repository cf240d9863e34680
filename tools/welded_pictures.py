"""Pictures of segmented welds for docs/pipeline.md ("Welded trunks").

Renders, with matplotlib, a welded tree's trunk coloured per vegbake branch piece next to
the generator's truth (one colour per logical branch), for the synthetic welded Y
(tests/synthetic_weld.py) and a welded ez-tree tree (tests/welded_corpus.py).

Run: python tools/welded_pictures.py [OUTDIR]   (default docs/screenshots)
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def _palette(n, seed):
    """Distinct hues (golden-ratio steps from a seeded start), so neighbours differ."""
    from matplotlib.colors import hsv_to_rgb

    h = (np.random.default_rng(seed).random() + 0.618034 * np.arange(max(n, 1))) % 1.0
    sat = np.where(np.arange(max(n, 1)) % 2, 0.55, 0.8)
    return hsv_to_rgb(np.stack([h, sat, np.full(len(h), 0.9)], axis=1))


def render(tree, truth, out, *, centre=None, radius=None, elev=12, azim=35, title=""):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from vegbake.metrics import logical_branches

    pos = tree.trunk.positions
    faces = tree.trunk.faces
    if centre is None:
        lo, hi = pos.min(axis=0), pos.max(axis=0)
        centre, radius = (lo + hi) / 2, float((hi - lo).max()) / 2
    centre = np.asarray(centre, float)
    keep = np.linalg.norm(pos[faces].mean(axis=1) - centre, axis=1) < 1.5 * radius
    f = faces[keep]
    logical, _, _ = logical_branches(truth.parent, truth.continuation)
    # per face: the piece of most of its corners (a face across a cut shows its majority)
    vb = tree.branches.vertex_branch[f]
    piece = np.where(vb[:, 1] == vb[:, 2], vb[:, 1], vb[:, 0])
    labels = ((piece, "vegbake branch pieces"), (logical[truth.face_branch[keep]],
                                                  "generator truth (logical branches)"))
    tri = pos[f][:, :, [0, 2, 1]]                 # glTF y-up -> matplotlib z-up
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1), 1e-12)[:, None]
    light = np.array([0.4, -0.6, 0.7])
    shade = 0.45 + 0.55 * np.abs(n @ (light / np.linalg.norm(light)))
    fig = plt.figure(figsize=(10, 5.2))
    c = centre[[0, 2, 1]]
    for i, (lab, name) in enumerate(labels):
        ax = fig.add_subplot(1, 2, i + 1, projection="3d")
        col = _palette(int(lab.max()) + 1, 7 + i)[lab] * shade[:, None]
        ax.add_collection3d(Poly3DCollection(tri, facecolors=np.clip(col, 0, 1),
                                             edgecolors="none"))
        ax.set_xlim(c[0] - radius, c[0] + radius)
        ax.set_ylim(c[1] - radius, c[1] + radius)
        ax.set_zlim(c[2] - radius, c[2] + radius)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev, azim)
        ax.set_axis_off()
        ax.set_title(name, fontsize=10)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    outdir = Path(argv[0]) if argv else ROOT / "docs" / "screenshots"
    outdir.mkdir(parents=True, exist_ok=True)
    import corpus
    import synthetic_weld
    import welded_corpus
    from vegbake.hierarchy.stage import HierarchyOptions, hierarchy
    from vegbake.pipeline import Context
    from vegbake.wind.stage import WindOptions, wind

    tree, truth = synthetic_weld.y_tree()
    ctx = Context(verbosity=0)
    tree = wind(hierarchy(tree, HierarchyOptions(), ctx), WindOptions(noise_size=32), ctx)
    render(tree, truth, outdir / "welded_y.png", centre=(0.15, 1.15, 0.0), radius=0.3,
           title="welded Y (manifold3d union of two tubes): the cut where the branch leaves")
    with tempfile.TemporaryDirectory() as tmp:
        e = corpus.generate(Path(tmp) / "ez", presets=["Aspen Small"], seeds=[1])[0]
        w = welded_corpus.weld(e.obj, e.truth, Path(tmp) / "w")
        tree, truth, _ = welded_corpus.build(w)
    render(tree, truth, outdir / "welded_aspen.png",
           title="ez-tree Aspen Small seed 1, welded: pieces vs truth")
    lo, hi = tree.trunk.positions.min(axis=0), tree.trunk.positions.max(axis=0)
    top = np.array([(lo[0] + hi[0]) / 2, lo[1] + 0.72 * (hi[1] - lo[1]), (lo[2] + hi[2]) / 2])
    render(tree, truth, outdir / "welded_aspen_crown.png", centre=top,
           radius=0.18 * float(hi[1] - lo[1]), title="the same, where the limbs leave the trunk")
    # a limit: Oak Small (seed 30895), where a twig as thick and as straight as the end of
    # the branch it leaves carries that branch on (docs/pipeline.md, "Limits")
    with tempfile.TemporaryDirectory() as tmp:
        e = corpus.generate(Path(tmp) / "ez", presets=["Oak Small"])[0]
        w = welded_corpus.weld(e.obj, e.truth, Path(tmp) / "w")
        tree, truth, _ = welded_corpus.build(w)
    pos = tree.trunk.positions
    base = pos[truth.rings[OAK_TWIG][0]].mean(axis=0)
    render(tree, truth, outdir / "welded_oak_limit.png", centre=base, radius=1.6, elev=20,
           azim=60, title=f"ez-tree Oak Small, welded: twig {OAK_TWIG} carries its parent on")
    return 0


#: The twig of Oak Small (preset seed) shown in welded_oak_limit.png.
OAK_TWIG = 23


if __name__ == "__main__":
    raise SystemExit(main())

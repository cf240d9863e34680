"""The strip of image pairs the LOD benches write (LOD 0 above, the level or impostor below)."""

from __future__ import annotations

import numpy as np


def write_strip(path, strips, caption: str, *, side: int = 128, nearest: bool = True,
                text_at: tuple = (3, 3)) -> None:
    """Save ``strips`` side by side as one PNG and print where.

    Parameters
    ----------
    path : path-like
    strips : list of (str, ((h, w, 3) uint8, (h, w, 3) uint8))
        Label, (the level's image, LOD 0's image); LOD 0 goes on top.
    caption : str
        What the two rows are, for the printed line.
    side : int
        Each image is resized to ``side`` x ``side``.
    nearest : bool
        Nearest-neighbour resizing (else PIL's default filter).
    text_at : (int, int)
        Where the label is drawn.
    """
    from PIL import Image, ImageDraw

    tiles = []
    for label, (img, ref) in strips:
        pair = np.concatenate([ref, img], axis=0)
        size = (side, 2 * side)
        im = (Image.fromarray(pair).resize(size, Image.NEAREST) if nearest
              else Image.fromarray(pair).resize(size))
        ImageDraw.Draw(im).text(text_at, label, fill=(0, 0, 0))
        tiles.append(np.asarray(im))
    Image.fromarray(np.concatenate(tiles, axis=1)).save(path)
    print("strip:", path, caption)

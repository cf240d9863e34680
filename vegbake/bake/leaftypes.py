"""The leaf set's types: :class:`LeafOptions`, :class:`LeafBake` and the names of its maps
and manifest (conventions: :mod:`vegbake.bake.leafset`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import OptionsError
from .hl2 import HL2Options
from .optics import DEFAULT_WAVELENGTH, REFERENCE_THICKNESS, LeafBiochemistry

#: The images every bake has.
IMAGE_KEYS = ("front_albedo", "front_normal", "front_translucency", "front_hl2",
              "back_albedo", "back_normal", "back_translucency", "back_hl2", "thickness")
MANIFEST_NAME = "leaf.json"
_FORMAT = "vegbake-leaf/1"
_REC709_Y = np.array([0.2126, 0.7152, 0.0722])
_STAGE = "leaf"


@dataclass(frozen=True)
class LeafOptions:
    """Options of a leaf bake.

    Attributes
    ----------
    biochemistry : LeafBiochemistry
        PROSPECT-D leaf parameters.
    wavelength : float
        nm, single-wavelength mode (Kusternig: 510 nm).
    rgb : bool
        Bake three HL2 maps at :data:`~vegbake.bake.optics.RGB_WAVELENGTHS` instead.
    reference_thickness : float
        mm, where the slab is fitted to PROSPECT.
    extent_mm : float
        Width of the whole image in mm (the texel size is ``extent_mm / size``);
        the procedural leaf is about 80 mm long and 44 mm wide in a 96 mm square.
    hl2 : HL2Options
    """

    biochemistry: LeafBiochemistry = field(default_factory=LeafBiochemistry)
    wavelength: float = DEFAULT_WAVELENGTH
    rgb: bool = False
    reference_thickness: float = REFERENCE_THICKNESS
    extent_mm: float = 96.0
    hl2: HL2Options = field(default_factory=HL2Options)

    def __post_init__(self):
        if not (np.isfinite(self.extent_mm) and self.extent_mm > 0):
            raise OptionsError(f"leaf extent must be > 0 mm, got {self.extent_mm}", stage=_STAGE,
                               fix="pass --extent-mm (the image width in millimetres)")


@dataclass(frozen=True)
class LeafBake:
    """A baked leaf texture set.

    Attributes
    ----------
    size : int
        Edge length of the (square) maps, texels.
    images : dict of str to ndarray
        :data:`IMAGE_KEYS` (see the module notes for each one's encoding); in RGB mode
        also ``front_hl2_r/g/b``, ``back_hl2_r/g/b`` (``*_hl2`` is then the green one).
    hl2_scale, hl2_bias : (3,) float
        Per-channel encoding of every HL2 map, ``code = c * scale + bias`` in [0, 1];
        decode ``c = (code - bias) / scale``.
    params : dict
        Optical parameters and provenance (JSON-ready).
    """

    size: int
    images: dict
    hl2_scale: np.ndarray
    hl2_bias: np.ndarray
    params: dict

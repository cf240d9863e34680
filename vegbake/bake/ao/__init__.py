"""Per-vertex ambient occlusion with translucent leaves (paper §3.4, PHYSICS.md §8).

Modules, in the order of the data:

* :mod:`.points` -- the distinct points to cast from (trunk vertices, both sides
  of leaf vertices; coincident slots share a point);
* :mod:`.scene` -- one Embree scene, bark and leaves told apart by primitive index;
* :mod:`.sampling` -- per-point sample sets (Fibonacci lattice by default) and
  the cosine-weighted hemisphere map;
* :mod:`.cast` -- visibility through leaf layers (Russian roulette or product),
  in threads, optionally in adaptive rounds;
* :mod:`.pilot` -- the ray count for the target error, from a pilot whose estimates the bake keeps;
* :mod:`.smooth` -- optional noise-guarded smoothing;
* :mod:`.stage` -- :class:`AOOptions`, :class:`AOResult` and :func:`bake_ao`.

The maths, sources and measured defaults are in ``docs/ao.md`` and ``docs/accuracy.md``.
"""

from .cast import (CHUNK_RAYS, DEFAULT_LEAF_COLOR, DEFAULT_LEAF_TRANSMITTANCE, TRANSMISSION_MODES,
                   accessibility, leaf_hit_transmittance, round_sizes, trace)
from .pilot import PILOT_LO_POINTS, PILOT_POINTS, PILOT_RAYS, auto_rays
from .points import BakePoints, bake_points, sample_points
from .sampling import (SAMPLING_METHODS, _low_discrepancy, blue_noise, cosine_hemisphere, fibonacci_lattice,
                       orthonormal_basis, owen_scramble, sobol_2d, unit_square_samples)
from .scene import AOScene, build_scene
from .smooth import SMOOTHING_NOISE_SIGMAS, SMOOTHING_NORMAL_POWER, WELD_NORMAL_COS, smooth_vertex_values
from .stage import BIAS_FRACTION, MAX_DISTANCE_FRACTION, AOOptions, AOResult, bake_ao, cone_accessibility, ray_lengths

__all__ = [
    "AOOptions", "AOResult", "bake_ao", "ray_lengths", "cone_accessibility",
    "SAMPLING_METHODS", "TRANSMISSION_MODES", "DEFAULT_LEAF_COLOR", "DEFAULT_LEAF_TRANSMITTANCE",
    "MAX_DISTANCE_FRACTION", "BIAS_FRACTION", "SMOOTHING_NORMAL_POWER", "SMOOTHING_NOISE_SIGMAS",
    "WELD_NORMAL_COS", "CHUNK_RAYS",
    "leaf_hit_transmittance", "unit_square_samples", "fibonacci_lattice", "sobol_2d", "owen_scramble",
    "blue_noise", "cosine_hemisphere", "orthonormal_basis", "sample_points", "bake_points", "BakePoints",
    "AOScene", "build_scene", "trace", "accessibility", "auto_rays", "PILOT_RAYS", "PILOT_POINTS", "PILOT_LO_POINTS", "round_sizes", "smooth_vertex_values",
]

"""The wind of docs/wind.md as a Geometry Nodes group: the numpy oracle
(``vegbake/wind/animate.py``) line by line, in float32 nodes.

The group reads the imported vertex attributes (weights, rows, curve offsets, leaf pivots;
glTF's Y-up axes, as the importer keeps custom attributes), looks up the branch table and the
noise by index from two data objects (Sample Index: exact values, no filtering), and moves
every vertex in the object's space (Blender's Z-up, which the importer made from glTF's Y-up
by (x, y, z) -> (x, -z, y)).  Time is the scene's (Scene Time, seconds) plus a "Time Offset"
input; "Strength" and "Direction" (degrees about the up axis, 0 = +X, 90 = Blender +Y, the
``--config`` azimuth) are the modifier's inputs; everything else is the file's parameters.
"""

from __future__ import annotations

import math

import bpy

from .maths import BEND_LIMIT, BEND_TERMS, FLUTTER_V, LEVEL_STEP, MIN_LENGTH, SINC_SMALL, TINY
from .nodes import Builder, call, new_group

__all__ = ["build_group"]

X = (1.0, 0.0, 0.0)
Y = (0.0, 1.0, 0.0)


F, V, G = "NodeSocketFloat", "NodeSocketVector", "NodeSocketGeometry"


def _lerp(b, p, q, f):
    return b.vadd(b.scale(p, b.sub(1.0, f)), b.scale(q, f))


def noise_group(name, size):
    """animate.sample_noise: manual bilinear, wrapping (row from v, column from u), the four
    texels read by index from the noise points (index row * S + column)."""
    tree, b, i, out = new_group(name, [("U", F), ("V", F), ("Noise", G)], [("Value", V)])
    s = float(size)
    x = b.sub(b.mul(i["U"], s), 0.5)
    y = b.sub(b.mul(i["V"], s), 0.5)
    x0, y0 = b.floor(x), b.floor(y)
    fx, fy = b.sub(x, x0), b.sub(y, y0)
    i0, j0 = b.fmod(x0, s), b.fmod(y0, s)
    i1, j1 = b.fmod(b.add(i0, 1.0), s), b.fmod(b.add(j0, 1.0), s)

    def tex(j, k):
        return b.lookup(i["Noise"], "noise", b.madd(j, s, k), "FLOAT_VECTOR")

    top = _lerp(b, tex(j0, i0), tex(j0, i1), fx)
    bot = _lerp(b, tex(j1, i0), tex(j1, i1), fx)
    b.put(out.inputs[0], _lerp(b, top, bot, fy))
    return tree


def _sinc(b, x):
    """animate._sinc: ``1 - x^2/6`` below SINC_SMALL, else ``sin x / x`` (a switch)."""
    small = b.sub(1.0, b.div(b.mul(x, x), 6.0))
    return b.select(b.lt(b.math("ABSOLUTE", x), SINC_SMALL), small, b.div(b.math("SINE", x), x))


def rotate_group(name):
    """animate.rotate_delta: how far V moves rotated about Omega by |Omega| radians."""
    tree, b, i, out = new_group(name, [("Vector", V), ("Omega", V)], [("Delta", V)])
    omega = i["Omega"]
    th = b.length(omega)
    s2 = _sinc(b, b.mul(th, 0.5))
    c1 = b.cross(omega, i["Vector"])
    b.put(out.inputs[0], b.vadd(b.scale(c1, _sinc(b, th)),
                                b.scale(b.cross(omega, c1), b.mul(b.mul(s2, s2), 0.5))))
    return tree


def _quat_rotate(b, qv, w, v):
    """animate.quat_rotate for one unit quaternion (qv, w)."""
    t = b.scale(b.cross(qv, v), 2.0)
    return b.vadd(b.vadd(v, b.scale(t, w)), b.cross(qv, t))


ROW_INPUTS = [("Noise", G), ("Clock", F), ("Wind", V), ("Strength", F), ("Level Offset", F),
              ("Amplitude", F), ("Push", F), ("Bend", F), ("Length", F)]


def bend_row_group(name, noise):
    """The part of one level of animate.branch_displacement that depends on the branch alone:
    decode_packed, the sway, its direction and beta (rod_terms).  A field on the branch-table
    points (attribute ``packed``), evaluated once per row and read per vertex by index."""
    tree, b, i, out = new_group(name, ROW_INPUTS, [("Axis", V), ("Toward", V), ("Beta", F)])
    texel = b.rgba(b.attribute("packed"))
    xyz = b.combine(*texel[:3])
    m = b.math("SQRT", b.madd(texel[3], texel[3], b.dot(xyz, xyz)))
    inv = b.div(1.0, b.math("MAXIMUM", m, TINY))
    qv, qw = b.scale(xyz, inv), b.mul(texel[3], inv)
    phase = b.sub(m, 1.0)
    right = _quat_rotate(b, qv, qw, X)
    up = _quat_rotate(b, qv, qw, Y)
    nz = b.separate(call(b, noise, U=b.add(i["Clock"], phase), V=b.add(phase, i["Level Offset"]),
                         Noise=i["Noise"])["Value"])
    ca = b.madd(b.dot(right, i["Wind"]), i["Push"], nz[0])
    cb = b.madd(b.dot(up, i["Wind"]), i["Push"], nz[1])
    sway = b.scale(b.vadd(b.scale(right, ca), b.scale(up, cb)), b.mul(i["Strength"], i["Amplitude"]))
    mag = b.length(sway)
    b.put(out.inputs[0], b.cross(right, up))
    b.put(out.inputs[1], b.scale(sway, b.div(1.0, b.math("MAXIMUM", mag, TINY))))
    beta = b.mul(b.math("TANH", b.div(b.div(b.mul(i["Bend"], mag), i["Length"]), BEND_LIMIT)),
                 BEND_LIMIT)
    b.put(out.inputs[2], beta)
    return tree


BEND_INPUTS = [("Weight", F), ("Valid", F), ("Curve", V), ("Axis", V), ("Toward", V), ("Beta", F),
               ("Bend", F), ("Length", F)]


def bend_group(name, rotate):
    """The per-vertex rest of one level: rod_terms (bend_series by Horner's rule) and
    rod_displacement with the curve offset, from the row's axis, sway direction and beta; and
    the level's turn (the rotation that carries what the levels above it moved)."""
    tree, b, i, out = new_group(name, BEND_INPUTS, [("Offset", V), ("Turn", V)])
    axis, toward, beta = i["Axis"], i["Toward"], i["Beta"]
    bend, length = i["Bend"], i["Length"]
    w = i["Weight"]
    m_exp = b.sub(bend, 1.0)
    u = b.mul(b.mul(beta, b.math("POWER", b.math("MAXIMUM", w, TINY), m_exp)), b.gt(w, 0.0))
    # Horner coefficients 1 / (n! (m n + 1)), n = 11 .. 1 (animate.bend_series)
    coef = [b.div(1.0, b.mul(b.madd(m_exp, float(n), 1.0), float(math.factorial(n))))
            for n in range(1, BEND_TERMS)]
    hx, hy = coef[-1], 0.0
    neg_u = b.mul(u, -1.0)
    for c in reversed(coef[:-1]):
        hx, hy = b.madd(hy, neg_u, c), b.mul(hx, u)
    gx, gy = b.mul(neg_u, hy), b.mul(u, hx)
    d = b.scale(b.vadd(b.scale(axis, gx), b.scale(toward, gy)), b.mul(w, length))
    turn = b.scale(b.cross(axis, toward), u)
    d = b.vadd(d, call(b, rotate, Vector=i["Curve"], Omega=turn)["Delta"])
    b.put(out.inputs[0], b.scale(d, i["Valid"]))
    b.put(out.inputs[1], b.scale(turn, i["Valid"]))
    return tree


LEAF_INPUTS = [("Vector", V), ("Pivot", V), ("Phase", F), ("Noise", G), ("Wind", V), ("Strength", F),
               ("Gust Clock", F), ("Flutter Clock", F), ("Leaf Turn", F), ("Gust", F),
               ("Flutter", F), ("Gust Scale", F)]


def leaf_group(name, noise, rotate):
    """animate.leaf_rotation and leaf_delta: the turn, then the flutter, about the petiole."""
    tree, b, i, out = new_group(name, LEAF_INPUTS, [("Delta", V)])
    w, s, gs = i["Wind"], i["Strength"], i["Gust Scale"]
    axis = b.vmath("NORMALIZE", b.cross(Y, w))
    turn = b.scale(axis, b.mul(i["Leaf Turn"], s))
    side = b.cross(w, Y)
    p0, phi = i["Pivot"], i["Phase"]
    g = call(b, noise, U=b.sub(b.div(b.dot(p0, w), gs), i["Gust Clock"]),
             V=b.div(b.dot(p0, side), gs), Noise=i["Noise"])["Value"]
    h = call(b, noise, U=b.add(i["Flutter Clock"], phi), V=b.add(phi, FLUTTER_V), Noise=i["Noise"])["Value"]
    e = b.separate(b.vadd(b.scale(g, i["Gust"]), b.scale(h, i["Flutter"])))
    flutter = b.scale(b.vadd(b.vadd(b.scale(w, e[0]), b.scale(Y, e[1])), b.scale(side, e[2])), s)
    d1 = call(b, rotate, Vector=i["Vector"], Omega=turn)["Delta"]
    d2 = call(b, rotate, Vector=b.vadd(i["Vector"], d1), Omega=flutter)["Delta"]
    b.put(out.inputs[0], b.vadd(d1, d2))
    return tree


def build_group(name, data, table_obj, noise_obj):
    """A Geometry Nodes group that applies the wind of ``data`` to its input geometry.

    Its helpers are groups too ("... noise", "... rotate", "... bend row", "... bend vertex",
    "... leaf"), so each is built once and reads like its function in the oracle.  What
    depends on the branch alone ("bend row": the frame, the noise, the sway) is a field on
    the branch-table points, evaluated once per row and read per vertex with Sample Index,
    as the shaders fetch one texel per level.

    Parameters
    ----------
    name : str
    data : glbdata.WindData
    table_obj, noise_obj : bpy.types.Object
        Point objects holding the branch table (``packed``) and the noise (``noise``).

    Returns
    -------
    bpy.types.GeometryNodeTree
    """
    p = data.params
    noise = noise_group(f"{name} noise", data.noise_size)
    rotate = rotate_group(f"{name} rotate")
    bend_row = bend_row_group(f"{name} bend row", noise)
    bend = bend_group(f"{name} bend vertex", rotate)
    leafg = leaf_group(f"{name} leaf", noise, rotate)
    tree = bpy.data.node_groups.new(name, "GeometryNodeTree")
    iface = tree.interface
    iface.new_socket("Geometry", in_out="INPUT", socket_type=G)
    strength = iface.new_socket("Strength", in_out="INPUT", socket_type=F)
    strength.default_value, strength.min_value, strength.max_value = float(p["strength"]), 0.0, 10.0
    direction = iface.new_socket("Direction", in_out="INPUT", socket_type=F)
    direction.description = "Degrees about the up axis: 0 blows along +X, 90 along +Y"
    direction.default_value, direction.min_value, direction.max_value = data.direction_degrees, -360.0, 360.0
    offset = iface.new_socket("Time Offset", in_out="INPUT", socket_type=F)
    offset.description = "Seconds added to the scene time"
    iface.new_socket("Geometry", in_out="OUTPUT", socket_type=G)
    b = Builder(tree)
    gin = b.node("NodeGroupInput")
    gout = b.node("NodeGroupOutput")
    s_in, dir_in, off_in = gin.outputs[1], gin.outputs[2], gin.outputs[3]
    table, noise_geo = b.table(table_obj), b.table(noise_obj)
    # animate.clocks: t_w = t mod period, each rate's phase modulo one tile
    tw = b.fmod(b.add(b.node("GeometryNodeInputSceneTime").outputs["Seconds"], off_in),
                float(p.get("period", 3600.0)))
    a = b.math("RADIANS", dir_in)
    wind = b.combine(b.math("COSINE", a), 0.0, b.mul(b.math("SINE", a), -1.0))   # wind_direction
    weights = b.rgba(b.attribute("_VEGBAKE_WIND_WEIGHTS"))
    rows = b.rgba(b.attribute("_VEGBAKE_WIND_ROWS"))
    cx, cy, cz = (b.rgba(b.attribute(f"_VEGBAKE_WIND_CURVE_{c}")) for c in "XYZ")
    pivot = b.rgba(b.attribute("_VEGBAKE_LEAF_PIVOT"))
    bx, by, bz = b.separate(b.node("GeometryNodeInputPosition").outputs[0])
    pos = b.combine(bx, bz, b.mul(by, -1.0))          # Blender Z-up -> glTF Y-up
    d = None
    # from the outermost level in, each turning what the levels above it moved
    # (animate.branch_displacement)
    for k in reversed(range(data.levels)):
        length = max(float(p["levelLength"][k]), MIN_LENGTH)
        row = call(b, bend_row, Noise=noise_geo, Clock=b.fract(b.mul(tw, float(p["speed"][k]))),
                   Wind=wind, Strength=s_in, Level_Offset=LEVEL_STEP * k,
                   Amplitude=float(p["amplitude"][k]), Push=float(p["push"]),
                   Bend=float(p["bend"][k]), Length=length)
        r = rows[k]
        step = call(b, bend, Weight=weights[k], Valid=b.gt(r, -0.5),
                    Curve=b.combine(cx[k], cy[k], cz[k]),
                    Axis=b.lookup(table, row["Axis"], r, "FLOAT_VECTOR"),
                    Toward=b.lookup(table, row["Toward"], r, "FLOAT_VECTOR"),
                    Beta=b.lookup(table, row["Beta"], r, "FLOAT"),
                    Bend=float(p["bend"][k]), Length=length)
        dk = step["Offset"]
        if d is not None:
            dk = b.vadd(dk, b.vadd(d, call(b, rotate, Vector=d, Omega=step["Turn"])["Delta"]))
        d = dk
    p0 = b.combine(*pivot[:3])
    leaf = call(b, leafg, Vector=b.vsub(pos, p0), Pivot=p0, Phase=pivot[3], Noise=noise_geo,
                Wind=wind, Strength=s_in,
                Gust_Clock=b.fract(b.mul(tw, float(p["gustSpeed"]) / float(p["gustScale"]))),
                Flutter_Clock=b.fract(b.mul(tw, float(p["flutterSpeed"]))),
                Leaf_Turn=float(p["leafTurn"]), Gust=float(p["gust"]), Flutter=float(p["flutter"]),
                Gust_Scale=float(p["gustScale"]))["Delta"]
    d = b.vadd(d, b.scale(leaf, b.attribute("vegbake_leaf", "FLOAT")))
    dx, dy, dz = b.separate(d)
    setp = b.node("GeometryNodeSetPosition")
    b.put(setp.inputs["Geometry"], gin.outputs[0])
    b.put(setp.inputs["Offset"], b.combine(dx, b.mul(dz, -1.0), dy))   # glTF -> Blender
    b.put(gout.inputs[0], setp.outputs[0])
    return tree

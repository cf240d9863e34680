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

import bpy

from .maths import BEND_LIMIT, SINC_SMALL, bend_coefficients
from .nodes import Builder

__all__ = ["build_group"]

X = (1.0, 0.0, 0.0)
Y = (0.0, 1.0, 0.0)


class _Wind:
    def __init__(self, b: Builder, data, table_obj, noise_obj, inputs):
        self.b, self.data = b, data
        self.table = b.table(table_obj)
        self.noise = b.table(noise_obj)
        self.s = data.noise_size
        self.strength, direction, offset = inputs
        p = data.params
        tw = b.fmod(b.add(b.node("GeometryNodeInputSceneTime").outputs["Seconds"], offset),
                    float(p.get("period", 3600.0)))
        self.clock = [b.fract(b.mul(tw, float(f))) for f in p["speed"]]
        self.c_flutter = b.fract(b.mul(tw, float(p["flutterSpeed"])))
        self.c_gust = b.fract(b.mul(tw, float(p["gustSpeed"]) / float(p["gustScale"])))
        a = b.math("RADIANS", direction)
        self.wind = b.combine(b.math("COSINE", a), 0.0, b.mul(b.math("SINE", a), -1.0))

    # animate.sample_noise: manual bilinear, wrapping (row from v, column from u)
    def sample_noise(self, u, v):
        b, s = self.b, float(self.s)
        x = b.sub(b.mul(u, s), 0.5)
        y = b.sub(b.mul(v, s), 0.5)
        x0, y0 = b.floor(x), b.floor(y)
        fx, fy = b.sub(x, x0), b.sub(y, y0)
        i0, j0 = b.fmod(x0, s), b.fmod(y0, s)
        i1, j1 = b.fmod(b.add(i0, 1.0), s), b.fmod(b.add(j0, 1.0), s)

        def tex(j, i):
            return b.lookup(self.noise, "noise", b.madd(j, s, i), "FLOAT_VECTOR")

        def lerp(p, q, f):
            return b.vadd(b.scale(p, b.sub(1.0, f)), b.scale(q, f))

        top = lerp(tex(j0, i0), tex(j0, i1), fx)
        bot = lerp(tex(j1, i0), tex(j1, i1), fx)
        return lerp(top, bot, fy)

    # animate.quat_rotate for one unit quaternion (x, y, z, w)
    def quat_rotate(self, qv, w, v):
        b = self.b
        t = b.scale(b.cross(qv, v), 2.0)
        return b.vadd(b.vadd(v, b.scale(t, w)), b.cross(qv, t))

    # animate._sinc
    def sinc(self, x):
        b = self.b
        small = b.sub(1.0, b.div(b.mul(x, x), 6.0))
        return b.select(b.lt(b.math("ABSOLUTE", x), SINC_SMALL), small,
                        b.div(b.math("SINE", x), x))

    # animate.rotate_delta
    def rotate_delta(self, v, omega):
        b = self.b
        th = b.length(omega)
        s2 = self.sinc(b.mul(th, 0.5))
        c1 = b.cross(omega, v)
        return b.vadd(b.scale(c1, self.sinc(th)), b.scale(b.cross(omega, c1), b.mul(b.mul(s2, s2), 0.5)))

    # animate.branch_displacement, level k (rod_terms, bend_series, rod_displacement)
    def level(self, k, weights, rows, curve):
        b, p = self.b, self.data.params
        r = rows[k]
        valid = b.gt(r, -0.5)
        texel = b.rgba(b.lookup(self.table, "packed", r, "FLOAT_COLOR"))
        m = b.math("SQRT", b.madd(texel[3], texel[3], b.dot(b.combine(*texel[:3]), b.combine(*texel[:3]))))
        inv = b.div(1.0, b.math("MAXIMUM", m, 1e-30))
        qv = b.scale(b.combine(*texel[:3]), inv)
        qw = b.mul(texel[3], inv)
        phase = b.sub(m, 1.0)
        right = self.quat_rotate(qv, qw, X)
        up = self.quat_rotate(qv, qw, Y)
        axis = b.cross(right, up)
        nz = b.separate(self.sample_noise(b.add(self.clock[k], phase), b.add(phase, 0.25 * k)))
        push = float(p["push"])
        ca = b.madd(b.dot(right, self.wind), push, nz[0])
        cb = b.madd(b.dot(up, self.wind), push, nz[1])
        amp = b.mul(self.strength, float(p["amplitude"][k]))
        sway = b.scale(b.vadd(b.scale(right, ca), b.scale(up, cb)), amp)
        mag = b.length(sway)
        toward = b.scale(sway, b.div(1.0, b.math("MAXIMUM", mag, 1e-30)))
        bend = float(p["bend"][k])
        length = max(float(p["levelLength"][k]), 1e-9)
        beta = b.mul(b.math("TANH", b.mul(mag, bend / length / BEND_LIMIT)), BEND_LIMIT)
        w = weights[k]
        arc = b.mul(w, length)
        wpos = b.gt(w, 0.0)
        u = b.mul(b.mul(beta, b.math("POWER", b.math("MAXIMUM", w, 1e-30), bend - 1.0)), wpos)
        coef = bend_coefficients(bend - 1.0)
        hx, hy = coef[-1], 0.0
        neg_u = b.mul(u, -1.0)
        for c in reversed(coef[:-1]):
            hx, hy = b.madd(hy, neg_u, c), b.mul(hx, u)
        gx = b.mul(neg_u, hy)
        gy = b.mul(u, hx)
        d = b.scale(b.vadd(b.scale(axis, gx), b.scale(toward, gy)), arc)
        d = b.vadd(d, self.rotate_delta(curve[k], b.scale(b.cross(axis, toward), u)))
        return b.scale(d, valid)

    # animate.leaf_rotation and leaf_delta
    def leaf_delta(self, v, pivot):
        b, p = self.b, self.data.params
        w = self.wind
        axis = b.vmath("NORMALIZE", b.cross(Y, w))
        turn = b.scale(axis, b.mul(self.strength, float(p["leafTurn"])))
        side = b.cross(w, Y)
        gs = float(p["gustScale"])
        p0 = b.combine(*pivot[:3])
        g = self.sample_noise(b.sub(b.div(b.dot(p0, w), gs), self.c_gust), b.div(b.dot(p0, side), gs))
        h = self.sample_noise(b.add(self.c_flutter, pivot[3]), b.add(pivot[3], 0.5))
        e = b.separate(b.vadd(b.scale(g, float(p["gust"])), b.scale(h, float(p["flutter"]))))
        flutter = b.scale(b.vadd(b.vadd(b.scale(w, e[0]), b.scale(Y, e[1])), b.scale(side, e[2])),
                          self.strength)
        d1 = self.rotate_delta(v, turn)
        return b.vadd(d1, self.rotate_delta(b.vadd(v, d1), flutter))


def build_group(name, data, table_obj, noise_obj):
    """A Geometry Nodes group that applies the wind of ``data`` to its input geometry.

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
    tree = bpy.data.node_groups.new(name, "GeometryNodeTree")
    iface = tree.interface
    iface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    strength = iface.new_socket("Strength", in_out="INPUT", socket_type="NodeSocketFloat")
    strength.default_value, strength.min_value, strength.max_value = float(data.params["strength"]), 0.0, 10.0
    direction = iface.new_socket("Direction", in_out="INPUT", socket_type="NodeSocketFloat")
    direction.description = "Degrees about the up axis: 0 blows along +X, 90 along +Y"
    direction.default_value, direction.min_value, direction.max_value = data.direction_degrees, -360.0, 360.0
    offset = iface.new_socket("Time Offset", in_out="INPUT", socket_type="NodeSocketFloat")
    offset.description = "Seconds added to the scene time"
    iface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    b = Builder(tree)
    gin = b.node("NodeGroupInput")
    gout = b.node("NodeGroupOutput")
    wind = _Wind(b, data, table_obj, noise_obj, (gin.outputs[1], gin.outputs[2], gin.outputs[3]))
    weights = b.rgba(b.attribute("_VEGBAKE_WIND_WEIGHTS"))
    rows = b.rgba(b.attribute("_VEGBAKE_WIND_ROWS"))
    cx, cy, cz = (b.rgba(b.attribute(f"_VEGBAKE_WIND_CURVE_{c}")) for c in "XYZ")
    curve = [b.combine(cx[k], cy[k], cz[k]) for k in range(4)]
    pivot = b.rgba(b.attribute("_VEGBAKE_LEAF_PIVOT"))
    leaf = b.attribute("vegbake_leaf", "FLOAT")
    bx, by, bz = b.separate(b.node("GeometryNodeInputPosition").outputs[0])
    pos = b.combine(bx, bz, b.mul(by, -1.0))          # Blender Z-up -> glTF Y-up
    d = None
    for k in range(data.levels):
        dk = wind.level(k, weights, rows, curve)
        d = dk if d is None else b.vadd(d, dk)
    rel = b.vsub(pos, b.combine(*pivot[:3]))
    d = b.vadd(d, b.scale(wind.leaf_delta(rel, pivot), leaf))
    dx, dy, dz = b.separate(d)
    setp = b.node("GeometryNodeSetPosition")
    tree.links.new(gin.outputs[0], setp.inputs["Geometry"])
    b.put(setp.inputs["Offset"], b.combine(dx, b.mul(dz, -1.0), dy))   # glTF -> Blender
    tree.links.new(setp.outputs[0], gout.inputs[0])
    return tree

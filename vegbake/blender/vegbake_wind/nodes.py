"""A small builder of Geometry Nodes graphs: each call adds a node and returns its output
socket, so the wind graph (graph.py) reads like the numpy oracle it reproduces.

Values are Blender sockets or Python constants (floats, 3-tuples); constants go into the
node's input, sockets are linked.  Every node is a plain Math / Vector Math / Sample Index
node: float32 arithmetic, no filtered texture lookup anywhere.
"""

from __future__ import annotations

import bpy

__all__ = ["Builder"]


def _is_socket(v):
    return isinstance(v, bpy.types.NodeSocket)


class Builder:
    """Adds nodes to ``tree`` (a GeometryNodeTree)."""

    def __init__(self, tree):
        self.tree = tree
        self.count = 0

    def node(self, kind, **props):
        n = self.tree.nodes.new(kind)
        for k, v in props.items():
            setattr(n, k, v)
        n.location = (200 * (self.count // 40), -120 * (self.count % 40))
        self.count += 1
        return n

    def put(self, sock, value):
        if _is_socket(value):
            self.tree.links.new(value, sock, verify_limits=False)
        else:
            sock.default_value = value

    # -- scalars ---------------------------------------------------------------------------
    def math(self, op, a, b=0.0, c=0.0):
        n = self.node("ShaderNodeMath", operation=op, use_clamp=False)
        for i, v in enumerate((a, b, c)):
            self.put(n.inputs[i], v)
        return n.outputs[0]

    def add(self, a, b):
        return self.math("ADD", a, b)

    def sub(self, a, b):
        return self.math("SUBTRACT", a, b)

    def mul(self, a, b):
        return self.math("MULTIPLY", a, b)

    def div(self, a, b):
        return self.math("DIVIDE", a, b)

    def madd(self, a, b, c):
        """``a * b + c``."""
        return self.math("MULTIPLY_ADD", a, b, c)

    def floor(self, a):
        return self.math("FLOOR", a)

    def fract(self, a):
        return self.math("FRACT", a)

    def fmod(self, a, b):
        """Floored modulo (the result has the sign of ``b``), as numpy's ``np.mod``."""
        return self.math("FLOORED_MODULO", a, b)

    def gt(self, a, b):
        """1.0 where ``a > b``, else 0.0."""
        return self.math("GREATER_THAN", a, b)

    def lt(self, a, b):
        return self.math("LESS_THAN", a, b)

    def select(self, cond, if_true, if_false):
        """``cond ? if_true : if_false`` for a 0/1 float ``cond`` (exact: a switch, not a blend)."""
        cmp = self.node("FunctionNodeCompare", data_type="FLOAT", operation="GREATER_THAN")
        self.put(cmp.inputs[0], cond)
        self.put(cmp.inputs[1], 0.5)
        vector = _is_socket(if_true) and if_true.type == "VECTOR"
        sw = self.node("GeometryNodeSwitch", input_type="VECTOR" if vector else "FLOAT")
        self.tree.links.new(cmp.outputs[0], sw.inputs[0], verify_limits=False)
        self.put(sw.inputs[1], if_false)
        self.put(sw.inputs[2], if_true)
        return sw.outputs[0]

    # -- vectors ---------------------------------------------------------------------------
    def vmath(self, op, a, b=(0.0, 0.0, 0.0), scale=None):
        n = self.node("ShaderNodeVectorMath", operation=op)
        self.put(n.inputs[0], a)
        self.put(n.inputs[1], b)
        if scale is not None:
            self.put(n.inputs[3], scale)
        return n.outputs[1] if op in ("DOT_PRODUCT", "LENGTH", "DISTANCE") else n.outputs[0]

    def vadd(self, a, b):
        return self.vmath("ADD", a, b)

    def vsub(self, a, b):
        return self.vmath("SUBTRACT", a, b)

    def scale(self, v, s):
        return self.vmath("SCALE", v, scale=s)

    def cross(self, a, b):
        return self.vmath("CROSS_PRODUCT", a, b)

    def dot(self, a, b):
        return self.vmath("DOT_PRODUCT", a, b)

    def length(self, v):
        return self.vmath("LENGTH", v)

    def combine(self, x, y, z):
        n = self.node("ShaderNodeCombineXYZ")
        for i, v in enumerate((x, y, z)):
            self.put(n.inputs[i], v)
        return n.outputs[0]

    def separate(self, v):
        n = self.node("ShaderNodeSeparateXYZ")
        self.put(n.inputs[0], v)
        return n.outputs[0], n.outputs[1], n.outputs[2]

    # -- data ------------------------------------------------------------------------------
    def attribute(self, name, data_type="FLOAT_COLOR"):
        """A named attribute of the evaluated geometry (a missing one reads as zeros)."""
        n = self.node("GeometryNodeInputNamedAttribute", data_type=data_type)
        n.inputs["Name"].default_value = name
        return n.outputs["Attribute"]

    def rgba(self, color):
        """The four channels of a float colour (an imported VEC4 attribute), exactly."""
        n = self.node("FunctionNodeSeparateColor", mode="RGB")
        self.put(n.inputs[0], color)
        return tuple(n.outputs[i] for i in range(4))

    def table(self, obj):
        """The geometry of a data object (the branch table or the noise), as stored."""
        n = self.node("GeometryNodeObjectInfo", transform_space="ORIGINAL")
        n.inputs["Object"].default_value = obj
        return n.outputs["Geometry"]

    def lookup(self, geometry, name, index, data_type):
        """Attribute ``name`` (or a field, a socket) of point ``index`` of ``geometry``: an
        exact indexed read; a field is evaluated on ``geometry``'s points, then read."""
        n = self.node("GeometryNodeSampleIndex", data_type=data_type, domain="POINT", clamp=False)
        self.tree.links.new(geometry, n.inputs["Geometry"], verify_limits=False)
        src = name if _is_socket(name) else self.attribute(name, data_type)
        self.tree.links.new(src, n.inputs[1], verify_limits=False)
        self.put(n.inputs["Index"], index)
        return n.outputs[0]


def new_group(name, inputs, outputs):
    """A node group with the given (name, socket type) inputs and outputs; returns
    (tree, Builder, group-input sockets by name, group-output node)."""
    tree = bpy.data.node_groups.new(name, "GeometryNodeTree")
    for n, kind in inputs:
        tree.interface.new_socket(n, in_out="INPUT", socket_type=kind)
    for n, kind in outputs:
        tree.interface.new_socket(n, in_out="OUTPUT", socket_type=kind)
    b = Builder(tree)
    gin = b.node("NodeGroupInput")
    gout = b.node("NodeGroupOutput")
    ins = {n: gin.outputs[i] for i, (n, _) in enumerate(inputs)}
    return tree, b, ins, gout


def call(b, group, **inputs):
    """A Group node of ``group`` in ``b``'s tree; its outputs by name."""
    n = b.node("GeometryNodeGroup")
    n.node_tree = group
    for key, value in inputs.items():
        b.put(n.inputs[key.replace("_", " ")], value)
    return {s.name: s for s in n.outputs}

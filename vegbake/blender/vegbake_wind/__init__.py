"""Blender add-on: vegbake's wind on an imported tree, played by the timeline.

Import a vegbake ``.glb`` (File > Import > glTF 2.0; Blender >= 4.2 keeps the wind
attributes exactly), select the tree and run **Object > Add vegbake wind** (or F3 "Add
vegbake wind").  The tree gets a Geometry Nodes modifier "vegbake wind" that evaluates
vegbake's wind (docs/wind.md) from the imported attributes and the file's branch table and
noise, read exactly by index; the modifier's inputs are Strength, Direction (degrees, 0 = +X,
90 = +Y) and Time Offset (seconds added to the scene time).  With the add-on enabled during
the import, the tree remembers its file; otherwise the operator asks for the ``.glb``.

Install: Edit > Preferences > Add-ons > Install from Disk, the zip that
``vegbake blender --addon vegbake_wind.zip`` writes; enable "vegbake wind".
``vegbake blender tree.glb -o tree.blend`` does the import and this step in one command.
"""

bl_info = {
    "name": "vegbake wind",
    "author": "vegbake",
    "version": (1, 0, 0),
    "blender": (4, 2, 0),
    "location": "View3D > Object > Add vegbake wind",
    "description": "Sways an imported vegbake tree with vegbake's wind (Geometry Nodes)",
    "category": "Animation",
}

_classes = []


def _operator():
    import bpy
    from bpy.props import FloatProperty, StringProperty

    from .apply import apply_wind, wind_objects
    from .glbdata import WindFileError, read_wind

    class VEGBAKE_OT_add_wind(bpy.types.Operator):
        """Sway the selected vegbake tree with vegbake's wind (a Geometry Nodes modifier)"""

        bl_idname = "vegbake.add_wind"
        bl_label = "Add vegbake wind"
        bl_options = {"REGISTER", "UNDO"}

        filepath: StringProperty(name="vegbake glb", subtype="FILE_PATH",
                                 description="The .glb the tree was imported from")
        filter_glob: StringProperty(default="*.glb;*.gltf", options={"HIDDEN"})
        strength: FloatProperty(name="Strength", default=-1.0, min=-1.0, max=10.0,
                                description="Wind strength (-1: the file's)")

        @classmethod
        def poll(cls, context):
            return bool(wind_objects(context.selected_objects))

        def _source(self, context):
            if self.filepath:
                return bpy.path.abspath(self.filepath)
            for obj in wind_objects(context.selected_objects):
                if obj.get("vegbake_glb"):
                    return bpy.path.abspath(obj["vegbake_glb"])
            return None

        def invoke(self, context, event):
            if self._source(context) is None:
                context.window_manager.fileselect_add(self)
                return {"RUNNING_MODAL"}
            return self.execute(context)

        def execute(self, context):
            src = self._source(context)
            if src is None:
                self.report({"ERROR"}, "Add vegbake wind: which .glb? set the operator's file path")
                return {"CANCELLED"}
            try:
                data = read_wind(src)
            except WindFileError as exc:
                self.report({"ERROR"}, str(exc))
                return {"CANCELLED"}
            done = apply_wind(context.selected_objects, data,
                              strength=None if self.strength < 0 else self.strength)
            self.report({"INFO"}, f"vegbake wind on {len(done)} object(s) from {src}")
            return {"FINISHED"}

    return VEGBAKE_OT_add_wind


def _menu(self, context):
    self.layout.operator("vegbake.add_wind")


class glTF2ImportUserExtension:
    """The glTF importer's hook: each imported wind mesh remembers the file it came from."""

    def __init__(self):
        self.extensions = []

    def gather_import_scene_after_nodes_hook(self, gltf_scene, blender_scene, gltf):
        from .apply import wind_objects

        src = (getattr(gltf, "import_settings", None) or {}).get("filepath")
        if not src:
            return
        objs = []
        for vnode in (gltf.vnodes.values() if hasattr(gltf.vnodes, "values") else gltf.vnodes):
            obj = getattr(vnode, "blender_object", None)
            if obj is not None:
                objs.append(obj)
        for obj in wind_objects(objs):
            obj["vegbake_glb"] = src


def register():
    import bpy

    if not _classes:
        _classes.append(_operator())
    for cls in _classes:
        bpy.utils.register_class(cls)
    bpy.types.VIEW3D_MT_object.append(_menu)


def unregister():
    import bpy

    bpy.types.VIEW3D_MT_object.remove(_menu)
    for cls in reversed(_classes):
        bpy.utils.unregister_class(cls)

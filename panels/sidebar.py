"""The Head Take sidebar tab (View3D > Sidebar > Head Take)."""
from __future__ import annotations

import bpy


class HEADTAKE_PT_take(bpy.types.Panel):
    bl_idname = "HEADTAKE_PT_take"
    bl_label = "Take"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Head Take"

    def draw(self, context):
        from ..addon.properties import take_collection_of
        layout = self.layout
        layout.operator("headtake.import_take", icon="IMPORT")
        coll = take_collection_of(context.active_object)
        if coll is None:
            layout.label(text="Select a take's head or control point", icon="INFO")
            return
        s = coll.headtake
        box = layout.box()
        box.label(text=s.take_name, icon="OUTLINER_COLLECTION")
        grid = box.grid_flow(columns=2, even_columns=True)
        grid.label(text="Frames"); grid.label(text=f"{s.frame_count}")
        grid.label(text="Vertices"); grid.label(text=f"{s.vertex_count:,}")
        grid.label(text="Control points"); grid.label(text=f"{s.control_count}")
        grid.label(text="FPS"); grid.label(text=f"{s.fps:g}")
        box.label(text=bpy.path.basename(s.source.rstrip("/")) or s.source, icon="FILE_FOLDER")
        obj = context.active_object
        if obj is not None and obj.headtake.role == "CONTROL_POINT":
            cp = layout.box()
            cp.label(text=obj.name, icon="EMPTY_DATA")
            cp.label(text=f"Group: {obj.headtake.control_group}")
            cp.prop(obj.headtake, "radius")


classes = (HEADTAKE_PT_take,)

"""Head Take's data on Blender datablocks: what a collection and its objects are to a take."""
from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty, StringProperty

ROLES = (
    ("NONE", "None", "Not part of a take"),
    ("HEAD", "Head", "The tracked head mesh, animated by its frame cache"),
    ("CONTROL_POINT", "Control Point", "A semantic control point riding on the take"),
    ("CONTROL_TRACKS", "Control Tracks", "Carries the tracked control point positions per frame"),
    ("HEAD_POSE", "Head Pose", "The rigid head transform of each frame"),
)


class HeadTakeObjectSettings(bpy.types.PropertyGroup):
    role: EnumProperty(name="Role", items=ROLES, default="NONE")
    control_index: IntProperty(name="Control Point Index", min=0)
    control_group: StringProperty(name="Group")
    radius: FloatProperty(name="Radius", description="Width of this control point's influence",
                          min=1e-5, default=0.02, subtype="DISTANCE", unit="LENGTH")


class HeadTakeCollectionSettings(bpy.types.PropertyGroup):
    is_take: BoolProperty(name="Is Take", default=False)
    take_name: StringProperty(name="Take")
    source: StringProperty(name="Source", description="Take folder this was imported from", subtype="DIR_PATH")
    frame_count: IntProperty(name="Frames", min=0)
    vertex_count: IntProperty(name="Vertices", min=0)
    control_count: IntProperty(name="Control Points", min=0)
    fps: FloatProperty(name="FPS", min=0.0)
    first_frame: IntProperty(name="First Scene Frame", default=1)
    vertex_cache: StringProperty(name="Vertex Cache", subtype="FILE_PATH")
    control_cache: StringProperty(name="Control Point Cache", subtype="FILE_PATH")
    head: PointerProperty(name="Head", type=bpy.types.Object)
    head_pose: PointerProperty(name="Head Pose", type=bpy.types.Object)
    control_tracks: PointerProperty(name="Control Tracks", type=bpy.types.Object)


classes = (HeadTakeObjectSettings, HeadTakeCollectionSettings)


def register_properties():
    bpy.types.Object.headtake = PointerProperty(type=HeadTakeObjectSettings)
    bpy.types.Collection.headtake = PointerProperty(type=HeadTakeCollectionSettings)


def unregister_properties():
    del bpy.types.Collection.headtake
    del bpy.types.Object.headtake


def take_collection_of(obj: bpy.types.Object | None):
    """The take collection `obj` belongs to (directly or through a child collection), or None."""
    if obj is None:
        return None
    for coll in bpy.data.collections:
        if coll.headtake.is_take and (coll.headtake.head == obj or coll.headtake.head_pose == obj
                                      or obj.name in coll.all_objects):
            return coll
    return None

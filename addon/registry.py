"""The one registry: every class Head Take registers, in order, and the menus and properties."""

from __future__ import annotations

import bpy

from ..operators import capture_ops, control_point_ops, edit_ops, import_take, texture_ops
from ..panels import sidebar
from . import properties, radiance_engine

classes = (
    *properties.classes,
    *import_take.classes,
    *edit_ops.classes,
    *control_point_ops.classes,
    *texture_ops.classes,
    *capture_ops.classes,
    *sidebar.classes,
    *radiance_engine.classes,
)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    properties.register_properties()
    radiance_engine.register_engine()
    bpy.types.TOPBAR_MT_file_import.append(import_take.menu_import)


def unregister():
    bpy.types.TOPBAR_MT_file_import.remove(import_take.menu_import)
    radiance_engine.unregister_engine()
    properties.unregister_properties()
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)

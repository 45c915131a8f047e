"""The one registry: every class Head Take registers, in order, and the menus and properties."""

from __future__ import annotations

import bpy

from ..operators import (
    capture_ops,
    control_point_ops,
    edit_ops,
    export_ops,
    import_multiface,
    import_take,
    make_take_ops,
    metrics_ops,
    nep_ops,
    part_ops,
    pose_ops,
    radiance_ops,
    texture_ops,
)
from ..panels import sidebar
from . import properties, radiance_engine

classes = (
    *properties.classes,
    *import_take.classes,
    *import_multiface.classes,
    *nep_ops.classes,
    *make_take_ops.classes,
    *edit_ops.classes,
    *part_ops.classes,
    *export_ops.classes,
    *pose_ops.classes,
    *metrics_ops.classes,
    *control_point_ops.classes,
    *texture_ops.classes,
    *capture_ops.classes,
    *radiance_ops.classes,
    *sidebar.classes,
    *radiance_engine.classes,
)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    properties.register_properties()
    radiance_engine.register_engine()
    bpy.types.TOPBAR_MT_file_import.append(import_take.menu_import)
    bpy.types.TOPBAR_MT_file_import.append(import_multiface.menu_import)
    bpy.types.TOPBAR_MT_file_import.append(make_take_ops.menu_import)
    bpy.types.TOPBAR_MT_file_import.append(nep_ops.menu_import)
    bpy.types.TOPBAR_MT_file_export.append(nep_ops.menu_export)
    bpy.types.VIEW3D_MT_object.append(make_take_ops.menu_object)
    bpy.types.TOPBAR_MT_file_export.append(export_ops.menu_export)


def unregister():
    bpy.types.TOPBAR_MT_file_export.remove(export_ops.menu_export)
    bpy.types.VIEW3D_MT_object.remove(make_take_ops.menu_object)
    bpy.types.TOPBAR_MT_file_export.remove(nep_ops.menu_export)
    bpy.types.TOPBAR_MT_file_import.remove(nep_ops.menu_import)
    bpy.types.TOPBAR_MT_file_import.remove(make_take_ops.menu_import)
    bpy.types.TOPBAR_MT_file_import.remove(import_multiface.menu_import)
    bpy.types.TOPBAR_MT_file_import.remove(import_take.menu_import)
    radiance_engine.unregister_engine()
    properties.unregister_properties()
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)

"""Fit Head Pose: key the take's head-pose empty again from the head's "Head Take Stable" group."""

from __future__ import annotations

import bpy

from ._run import Work


class HEADTAKE_OT_fit_head_pose(Work, bpy.types.Operator):
    """Fit the head pose of every frame to the vertices in the head's "Head Take Stable" vertex group (empty or missing: find the rigid part again and fill the group)"""

    bl_idname = "headtake.fit_head_pose"
    bl_label = "Fit Head Pose"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        from ..addon.properties import take_collection_of

        coll = take_collection_of(context.active_object)
        if coll is None or coll.headtake.head is None or coll.headtake.head_pose is None:
            cls.poll_message_set("Select a take's head or one of its control points")
            return False
        if context.mode != "OBJECT":
            cls.poll_message_set("Leave Edit Mode first, so the vertex group is stored")
            return False
        return True

    def work(self, context):
        from ..addon import take_objects
        from ..addon.properties import take_collection_of
        from ..core.take import load_take

        s = take_collection_of(context.active_object).headtake
        take = load_take(s.source)
        context.window_manager.progress_update(0.3)
        count, found = take_objects.refit_head_pose(s, take)
        how = "the rigid part found" if found else "the stable vertex group"
        return f"Head pose fitted to {count} of {take.vertex_count} vertices ({how})"


classes = (HEADTAKE_OT_fit_head_pose,)

"""Fit Head Pose: key the take's head-pose empty again from the head's "Head Take Stable" group."""

from __future__ import annotations

import bpy


class HEADTAKE_OT_fit_head_pose(bpy.types.Operator):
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

    def execute(self, context):
        from ..addon import take_objects
        from ..addon.properties import take_collection_of
        from ..core.errors import TakeError
        from ..core.take import load_take

        s = take_collection_of(context.active_object).headtake
        wm = context.window_manager
        wm.progress_begin(0.0, 1.0)
        try:
            take = load_take(s.source)
            wm.progress_update(0.3)
            count, found = take_objects.refit_head_pose(s, take)
        except (TakeError, ValueError, OSError) as exc:
            self.report({"ERROR"}, f"Head Take: {exc}")
            return {"CANCELLED"}
        finally:
            wm.progress_end()
        how = "the rigid part found" if found else "the stable vertex group"
        self.report({"INFO"}, f"Head pose fitted to {count} of {take.vertex_count} vertices ({how})")
        return {"FINISHED"}


classes = (HEADTAKE_OT_fit_head_pose,)

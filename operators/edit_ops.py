"""Operators that edit a take: propagate, reset, mirror, remove, bind, bake."""

from __future__ import annotations

import time
from pathlib import Path

import bpy
from bpy.props import BoolProperty, FloatProperty, IntProperty, StringProperty

from ._run import Work


def _take(context):
    from ..addon.properties import take_collection_of

    return take_collection_of(context.active_object)


class _TakeOperator:
    @classmethod
    def poll(cls, context):
        coll = _take(context)
        if coll is None:
            cls.poll_message_set("Select a take's head or one of its control points")
            return False
        return True


def check_control_points(settings) -> str | None:
    """Why the take's control points cannot be edited now, or None."""
    import math

    from ..addon import take_edits

    tracks = settings.control_tracks
    count = len(tracks.data.vertices)
    for obj in take_edits.control_points(settings):
        k = obj.headtake.control_index
        if (
            obj.parent != tracks
            or obj.parent_type != "VERTEX"
            or not 0 <= obj.parent_vertices[0] < count
            or obj.parent_vertices[0] != k
        ):
            return f"control point '{obj.name}' (index {k}) sits on no control track vertex"
        if not all(math.isfinite(c) for c in obj.location):
            return f"control point '{obj.name}' (index {k}) has a NaN or Inf offset"
        if not obj.headtake.radius > 0:
            return f"control point '{obj.name}' (index {k}) has radius {obj.headtake.radius}; it must be > 0"
    return None


class HEADTAKE_OT_propagate_edit(_TakeOperator, Work, bpy.types.Operator):
    """Turn the control points moved on this frame into an edit of the whole take (or a frame range), in the head's own frame"""

    bl_idname = "headtake.propagate_edit"
    bl_label = "Propagate Edit"
    bl_options = {"REGISTER", "UNDO"}

    name: StringProperty(name="Name", default="Edit")
    use_range: BoolProperty(
        name="Frame Range", default=False, description="Apply the edit to a range of frames only"
    )
    start: IntProperty(name="Start", default=1, description="First scene frame of the edit")
    end: IntProperty(name="End", default=250, description="Last scene frame of the edit")
    ease_in: FloatProperty(name="Ease In", min=0.0, default=0.0, description="Frames to fade the edit in")
    ease_out: FloatProperty(name="Ease Out", min=0.0, default=0.0, description="Frames to fade the edit out")

    def invoke(self, context, event):
        s = _take(context).headtake
        self.start, self.end = s.first_frame, s.first_frame + s.frame_count - 1
        return context.window_manager.invoke_props_dialog(self)

    def work(self, context):
        from ..addon import take_edits

        s = _take(context).headtake
        problem = check_control_points(s)
        if problem:
            raise ValueError(problem)
        first = s.first_frame
        start = self.start - first if self.use_range else None
        end = self.end - first if self.use_range else None
        edit = take_edits.propagate(context, s, self.name, start, end, self.ease_in, self.ease_out)
        moved = int((abs(edit.deltas).max(axis=1) > 0).sum())
        return (
            f"Propagated edit '{s.edits[-1].name}': {moved} control points, "
            f"{f'frames {self.start}-{self.end}' if self.use_range else 'every frame'}"
        )


class HEADTAKE_OT_reset_edit(_TakeOperator, bpy.types.Operator):
    """Put control points moved on this frame back on their tracks (the not yet propagated edit)"""

    bl_idname = "headtake.reset_edit"
    bl_label = "Reset Edit"
    bl_options = {"REGISTER", "UNDO"}

    selected_only: BoolProperty(name="Selected Only", default=False)

    def execute(self, context):
        from ..addon import take_edits

        s = _take(context).headtake
        count = 0
        for obj in take_edits.control_points(s):
            if (not self.selected_only or obj.select_get()) and any(obj.location):
                obj.location = (0.0, 0.0, 0.0)
                count += 1
        self.report({"INFO"}, f"Reset {count} control points")
        return {"FINISHED"}


class HEADTAKE_OT_mirror_edit(_TakeOperator, bpy.types.Operator):
    """Copy the moves of the selected control points onto their left/right partners, mirrored"""

    bl_idname = "headtake.mirror_edit"
    bl_label = "Mirror Edit"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        from ..addon import take_edits

        s = _take(context).headtake
        selected = {o.headtake.control_index for o in take_edits.control_points(s) if o.select_get()}
        if not selected:
            self.report({"WARNING"}, "Select the control points to mirror")
            return {"CANCELLED"}
        count = take_edits.mirror_offsets(s, selected)
        self.report({"INFO"}, f"Mirrored {count} control points")
        return {"FINISHED"}


class HEADTAKE_OT_remove_edit(_TakeOperator, Work, bpy.types.Operator):
    """Remove a propagated edit from the take"""

    bl_idname = "headtake.remove_edit"
    bl_label = "Remove Edit"
    bl_options = {"REGISTER", "UNDO"}

    index: IntProperty(name="Index", default=-1, description="Edit to remove (-1: the active one)")

    def work(self, context):
        from ..addon import take_edits

        s = _take(context).headtake
        i = s.active_edit if self.index < 0 else self.index
        if not 0 <= i < len(s.edits):
            raise ValueError(f"no edit {i}")
        name = s.edits[i].name
        take_edits.remove_edit(s, i)
        s.active_edit = min(s.active_edit, max(0, len(s.edits) - 1))
        return f"Removed edit '{name}'"


class HEADTAKE_OT_bind_weights(_TakeOperator, Work, bpy.types.Operator):
    """Bind each vertex to its strongest control points on this frame: fast playback (Bound evaluation)"""

    bl_idname = "headtake.bind_weights"
    bl_label = "Bind Weights"
    bl_options = {"REGISTER", "UNDO"}

    def work(self, context):
        from ..addon import take_edits
        from ..core.take import load_take

        s = _take(context).headtake
        frame = take_edits.take_frame(s, context.scene)
        if not 0 <= frame < s.frame_count:
            raise ValueError(f"scene frame {context.scene.frame_current} is outside the take")
        take = load_take(s.source, check_finite=False)
        take_edits.bind(s, take, frame)
        s.evaluation = "BOUND"
        return f"Bound {s.vertex_count} vertices on take frame {frame}"


class HEADTAKE_OT_bake_edit(_TakeOperator, Work, bpy.types.Operator):
    """Write the edited take, every frame warped, as a new take folder"""

    bl_idname = "headtake.bake_edit"
    bl_label = "Bake Edit"
    bl_options = {"REGISTER"}

    directory: StringProperty(name="Folder", subtype="DIR_PATH")

    stepped = browse = True
    cancelled_report = "Bake cancelled: nothing was written"

    def work(self, context):
        from ..addon import take_edits
        from ..core.take import load_take

        s = _take(context).headtake
        if not self.directory:
            raise ValueError("choose a folder to bake into")
        folder = Path(bpy.path.abspath(self.directory))
        if folder.resolve() == Path(s.source).resolve():
            raise ValueError("bake into a new folder, not over the source take")
        started = time.perf_counter()
        yield 0.0, "reading the take"
        take = load_take(s.source)
        yield from take_edits.bake_steps(s, take, folder)
        return f"Baked {s.frame_count} edited frames to {folder} in {time.perf_counter() - started:.1f} s"


classes = (
    HEADTAKE_OT_propagate_edit,
    HEADTAKE_OT_reset_edit,
    HEADTAKE_OT_mirror_edit,
    HEADTAKE_OT_remove_edit,
    HEADTAKE_OT_bind_weights,
    HEADTAKE_OT_bake_edit,
)

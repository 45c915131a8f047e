"""Takes from anything animated: Make Take from Object, and File > Import of Alembic files and of
folders of OBJ/PLY frames (each becomes a take folder, then the usual Head Take objects)."""

from __future__ import annotations

import time
from pathlib import Path

import bpy
from bpy.props import BoolProperty, FloatProperty, IntProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

_ERRORS = (ValueError, OSError)  # TakeError is a ValueError


class _StepsOperator:
    """Runs `steps(context)`, a generator of (done, total) whose return value goes to `finished`:
    modal with progress and Esc when invoked from the interface, to the end inside execute() else."""

    interactive: BoolProperty(options={"HIDDEN", "SKIP_SAVE"})
    _steps = None
    _timer = None
    _started = 0.0

    def steps(self, context):
        raise NotImplementedError

    def finished(self, context, result) -> set:
        raise NotImplementedError

    def execute(self, context):
        self._started = time.perf_counter()
        steps = self.steps(context)
        if self.interactive and context.window is not None:
            return self._start_modal(context, steps)
        wm = context.window_manager
        wm.progress_begin(0.0, 1.0)
        try:
            while True:
                done, total = next(steps)
                wm.progress_update(done / max(total, 1))
        except StopIteration as stop:
            result = stop.value
        except _ERRORS as exc:
            self.report({"ERROR"}, f"Head Take: {exc}")
            return {"CANCELLED"}
        finally:
            steps.close()
            wm.progress_end()
        return self._finish_with(context, result)

    def _finish_with(self, context, result) -> set:
        try:
            return self.finished(context, result)
        except _ERRORS as exc:
            self.report({"ERROR"}, f"Head Take: {exc}")
            return {"CANCELLED"}

    def _start_modal(self, context, steps):
        self._steps = steps
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.01, window=context.window)
        wm.progress_begin(0.0, 1.0)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type == "ESC":
            self._stop(context)
            self.report({"WARNING"}, f"{self.bl_label} cancelled: nothing was written")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        until = time.perf_counter() + 0.1  # several steps per tick: a frame is a few milliseconds
        done = total = 0
        try:
            while time.perf_counter() < until:
                done, total = next(self._steps)
        except StopIteration as stop:
            self._stop(context)
            return self._finish_with(context, stop.value)
        except _ERRORS as exc:
            self._stop(context)
            self.report({"ERROR"}, f"Head Take: {exc}")
            return {"CANCELLED"}
        context.window_manager.progress_update(done / max(total, 1))
        context.workspace.status_text_set(f"{self.bl_label}: frame {done} of {total} (Esc to cancel)")
        return {"RUNNING_MODAL"}

    def _stop(self, context):
        wm = context.window_manager
        if self._steps is not None:
            self._steps.close()  # runs the steps' cleanup: frames restored, nothing half-written
            self._steps = None
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        context.workspace.status_text_set(None)


def _fps(context, fps: float) -> float:
    render = context.scene.render
    return fps if fps > 0 else render.fps / render.fps_base


def _import_new_take(op, context, take_json: Path, first_frame: int) -> set:
    """Import a take folder just written; if that fails, remove the folder too."""
    import shutil

    from ..addon import take_objects
    from ..core.take import load_take

    try:
        take = load_take(take_json)
        collection = take_objects.import_take(context, take, first_frame=first_frame)
    except BaseException:
        shutil.rmtree(take_json.parent, ignore_errors=True)
        raise
    for obj in context.view_layer.objects.selected:
        obj.select_set(False)
    head = collection.headtake.head
    head.select_set(True)
    context.view_layer.objects.active = head
    op.report(
        {"INFO"},
        f"Imported '{take.name}' as a take: {take.frame_count} frames, {take.vertex_count:,} vertices "
        f"in {time.perf_counter() - op._started:.2f} s (take folder {take_json.parent})",
    )
    return {"FINISHED"}


class _NewTakeOptions:
    take_folder: StringProperty(
        name="Take Folder",
        subtype="DIR_PATH",
        description="Where the take folder is written; empty: beside the source, named '<source>_take'",
    )
    fps: FloatProperty(
        name="FPS", default=0.0, min=0.0, soft_max=240.0, description="Frames per second; 0: the scene's"
    )
    first_frame: IntProperty(
        name="First Frame", default=1, min=0, description="Scene frame that shows the take's frame 0"
    )
    overwrite: BoolProperty(
        name="Overwrite Take", default=False, description="Replace a take already in the take folder"
    )

    def destination(self, source: Path, name: str) -> Path:
        if self.take_folder:
            return Path(bpy.path.abspath(self.take_folder))
        return source.parent / f"{name}_take"


class HEADTAKE_OT_make_take(_StepsOperator, bpy.types.Operator):
    """Write the active mesh, as it is evaluated on every frame of the range (Alembic, Mesh Cache, shape keys, armature, modifiers), as a take folder"""

    bl_idname = "headtake.make_take"
    bl_label = "Make Take from Object"
    bl_options = {"REGISTER"}  # writes files only: the scene is left as it was

    directory: StringProperty(name="Take Folder", subtype="DIR_PATH")
    use_scene_range: BoolProperty(name="Scene Frame Range", default=True)
    frame_start: IntProperty(name="Start", default=1)
    frame_end: IntProperty(name="End", default=250)
    take_name: StringProperty(name="Name", description="Take name; empty: the object's name")
    overwrite: BoolProperty(
        name="Overwrite Take", default=False, description="Replace a take already in the folder"
    )

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        if obj is None or obj.type != "MESH":
            cls.poll_message_set("Select the mesh object to make a take of")
            return False
        return True

    def invoke(self, context, event):
        self.interactive = True
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def steps(self, context):
        from ..addon import take_sources

        if not self.directory:
            raise ValueError("choose a folder for the take")
        self._object_name = context.active_object.name
        scene_range = self.use_scene_range
        return take_sources.make_take_steps(
            context,
            context.active_object,
            Path(bpy.path.abspath(self.directory)),
            None if scene_range else self.frame_start,
            None if scene_range else self.frame_end,
            name=self.take_name or None,
            overwrite=self.overwrite,
        )

    def execute(self, context):
        if not self.directory:
            self.report({"ERROR"}, "Head Take: choose a folder for the take")
            return {"CANCELLED"}
        return super().execute(context)

    def finished(self, context, result):
        import json

        meta = json.loads(Path(result).read_text())
        self.report(
            {"INFO"},
            f"Made take '{meta['name']}' from '{self._object_name}': {meta['frame_count']} frames, "
            f"{meta['vertex_count']:,} vertices in {time.perf_counter() - self._started:.2f} s, "
            f"written to {Path(result).parent}",
        )
        return {"FINISHED"}


class HEADTAKE_OT_import_alembic(_NewTakeOptions, _StepsOperator, bpy.types.Operator, ImportHelper):
    """Import an Alembic (.abc) mesh animation as a Head Take: Blender's Alembic importer, then a take folder, then the take"""

    bl_idname = "headtake.import_alembic"
    bl_label = "Import Alembic as Head Take"
    bl_options = {"REGISTER", "UNDO"}

    filename_ext = ".abc"
    filter_glob: StringProperty(default="*.abc", options={"HIDDEN"})

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    def invoke(self, context, event):
        self.interactive = True
        return ImportHelper.invoke(self, context, event)

    def steps(self, context):
        from ..addon import take_sources

        source = Path(bpy.path.abspath(self.filepath))
        return take_sources.import_alembic_steps(
            context,
            source,
            self.destination(source, source.stem),
            _fps(context, self.fps),
            overwrite=self.overwrite,
        )

    def finished(self, context, result):
        return _import_new_take(self, context, Path(result), self.first_frame)


class HEADTAKE_OT_import_frames(_NewTakeOptions, _StepsOperator, bpy.types.Operator):
    """Import a folder of OBJ or PLY frames (one file per frame, one topology) as a Head Take"""

    bl_idname = "headtake.import_frames"
    bl_label = "Import Mesh Frames as Head Take"
    bl_options = {"REGISTER", "UNDO"}

    directory: StringProperty(name="Frames Folder", subtype="DIR_PATH")
    filter_folder: BoolProperty(default=True, options={"HIDDEN"})
    filter_glob: StringProperty(default="*.obj;*.ply", options={"HIDDEN"})

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    def invoke(self, context, event):
        self.interactive = True
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def steps(self, context):
        return _frame_folder_steps(
            Path(bpy.path.abspath(self.directory)), self, _fps(context, self.fps), self.overwrite
        )

    def execute(self, context):
        if not self.directory:
            self.report({"ERROR"}, "Head Take: choose the folder of frames")
            return {"CANCELLED"}
        return super().execute(context)

    def finished(self, context, result):
        return _import_new_take(self, context, Path(result), self.first_frame)


def _frame_folder_steps(frames: Path, options: _NewTakeOptions, fps: float, overwrite: bool):
    from ..core import obj_frames
    from ..core.new_take import check_destination, write_new_take

    frames = frames.resolve()
    destination = check_destination(options.destination(frames, frames.name), overwrite)
    take = yield from obj_frames.read_frame_folder(frames, fps)
    return write_new_take(take, destination, overwrite=overwrite)


def menu_import(self, context):
    self.layout.operator(HEADTAKE_OT_import_alembic.bl_idname, text="Head Take from Alembic (.abc)")
    self.layout.operator(
        HEADTAKE_OT_import_frames.bl_idname, text="Head Take from Mesh Frames (OBJ/PLY folder)"
    )


def menu_object(self, context):
    self.layout.operator(HEADTAKE_OT_make_take.bl_idname, icon="FILE_FOLDER")


classes = (HEADTAKE_OT_make_take, HEADTAKE_OT_import_alembic, HEADTAKE_OT_import_frames)

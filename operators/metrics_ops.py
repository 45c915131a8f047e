"""Compare to Take: measure another take against the selected take's head on the current frame,
and show the per-vertex error on the head as a heat map (a colour attribute, clamped at 5 mm)."""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty, IntProperty, StringProperty

from ._run import Work

ERROR_COLOURS = "Head Take Error"  # per-vertex RGBA on the colour bar
ERROR_MM = "Head Take Error mm"  # per-vertex s2m in mm, for the artist's own node setups


class HEADTAKE_OT_compare_takes(Work, bpy.types.Operator):
    """Measure another take (choose its folder) against this take on the current frame: s2m, v2v, Chamfer and F-score, whole face and per part; the per-vertex error shows on the head (blue 0 mm to red 5 mm)"""

    bl_idname = "headtake.compare_takes"
    bl_label = "Compare to Take..."
    bl_options = {"REGISTER", "UNDO"}
    stepped = True
    browse = True

    directory: StringProperty(subtype="DIR_PATH")
    procrustes: BoolProperty(name="After Similarity Fit (PP)", default=False)
    samples: IntProperty(name="Surface Samples", default=150_000, min=0)

    @classmethod
    def poll(cls, context):
        from ..addon.properties import take_collection_of

        coll = take_collection_of(context.active_object)
        if coll is None or coll.headtake.head is None:
            cls.poll_message_set("Select a take's head or one of its control points")
            return False
        if context.mode != "OBJECT":
            cls.poll_message_set("Leave Edit Mode first")
            return False
        return True

    def work(self, context):
        from pathlib import Path

        from ..addon.properties import take_collection_of
        from ..core import metrics
        from ..core.take import load_take

        s = take_collection_of(context.active_object).headtake
        head = s.head
        frame = context.scene.frame_current - s.first_frame
        folder = Path(bpy.path.abspath(self.directory))
        procrustes, samples = self.procrustes, self.samples
        yield 0.0, "reading the takes"
        reference, other = load_take(s.source), load_take(folder)
        if len(head.data.vertices) != reference.vertex_count:
            raise ValueError(
                f"{head.name}: the head has {len(head.data.vertices)} vertices, its take {reference.vertex_count}"
            )
        yield 0.1, f"measuring take frame {frame}"
        report = metrics.compare_takes(reference, other, [frame], procrustes, samples)
        yield 0.9, "colouring the head"
        paint_error(head.data, report["last_s2m"])
        head["headtake_metrics"] = _json_safe(metrics.public(report))
        fscore = "" if report["fscore"] is None else f", F-score at 1 mm {report['fscore']:.3f}"
        return (
            f"{other.name} against {reference.name}, frame {frame}: s2m median {report['s2m_median_mm']:.3f} mm, "
            f"{report['under_1mm']:.1%} under 1 mm{fscore}; heat map '{ERROR_COLOURS}' (blue 0 mm to red 5 mm)"
        )


def paint_error(mesh, distances) -> None:
    """Per-vertex distances (N,) metres onto the mesh as the heat colours and as mm."""
    import numpy as np

    from ..core.metrics import heat_colours

    for name, kind in ((ERROR_COLOURS, "FLOAT_COLOR"), (ERROR_MM, "FLOAT")):
        old = mesh.attributes.get(name)
        if old is not None:
            mesh.attributes.remove(old)
        mesh.attributes.new(name, kind, "POINT")
    mesh.attributes[ERROR_COLOURS].data.foreach_set("color", heat_colours(distances).ravel())
    mesh.attributes[ERROR_MM].data.foreach_set("value", (np.asarray(distances) * 1e3).astype(np.float32))
    mesh.color_attributes.active_color = mesh.color_attributes[ERROR_COLOURS]
    mesh.update()


def _json_safe(value):
    """The report as ID properties hold it: None becomes -1."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_json_safe(v) for v in value]
    return -1.0 if value is None else value


classes = (HEADTAKE_OT_compare_takes,)

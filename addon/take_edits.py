"""Edits of an imported take in Blender: the warp modifier, live offsets, propagation, baking.

The artist drags control-point empties on some frame; their offsets from their tracks are the live
edit, shown at once by the warp modifier. Propagate turns the offsets into an edit: a small mesh
holding one head-space delta per control point (and a radius scale attribute), plus a keyed weight
on the modifier, and puts the empties back on their tracks. Edits stack, mute and remove.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import bpy
import numpy as np

from ..core import edits as core_edits
from ..core import pose, symmetry
from ..core import warp as core_warp
from ..core.steps import part
from ..core.steps import run as run_steps
from . import animation, warp_nodes


def control_points(settings):
    """The take's control-point empties, in control-point order."""
    return sorted(
        (o for o in settings.control_tracks.children if o.headtake.role == "CONTROL_POINT"),
        key=lambda o: o.headtake.control_index,
    )


def modifier(settings):
    return settings.head.modifiers.get(warp_nodes.MODIFIER)


def ensure_warp(settings) -> bpy.types.Modifier:
    """The head's warp modifier after its frame cache, with the take's group built."""
    mod = modifier(settings)
    if mod is None:
        mod = settings.head.modifiers.new(warp_nodes.MODIFIER, "NODES")
    mod.node_group = warp_nodes.take_group(settings, list(settings.edits))
    sync_modifier_inputs(settings)
    return mod


def sync_modifier_inputs(settings) -> None:
    mod = modifier(settings)
    if mod is None or mod.node_group is None:
        return
    ids = {
        item.name: item.identifier
        for item in mod.node_group.interface.items_tree
        if item.item_type == "SOCKET" and item.in_out == "INPUT"
    }
    mod[ids["Local"]] = settings.warp_mode == "LOCAL"
    if "NeP Code" in ids:
        mod[ids["NeP Code"]] = settings.warp_mode == "NEP_CODE"
    mod[ids["Background"]] = settings.background_weight
    mod[ids["Bound"]] = settings.evaluation == "BOUND"
    settings.head.update_tag()


def ensure_nep_reach(settings) -> bpy.types.Object:
    """The take's reach object for the NeP Code warp: one vertex per head vertex holding, on each
    frame, core.warp.nep_code_reach (the squared distance inside which its 32 nearest control points
    lie, then the 32nd and 33rd's indices), streamed from nep_code_reach.pc2 beside the vertex cache."""
    from ..core import pc2
    from ..core.take import load_take

    if settings.nep_reach is not None:
        return settings.nep_reach
    take = load_take(settings.source, check_finite=False)
    controls = take.control_point_positions()
    reach = np.zeros((take.frame_count, take.vertex_count, 3), np.float32)
    for t in range(take.frame_count):
        reach[t] = core_warp.nep_code_reach(take.vertices[t], controls[t])
    cache = Path(settings.vertex_cache).with_name("nep_code_reach.pc2")
    pc2.write_pc2(cache, reach)
    mesh = bpy.data.meshes.new(f"{settings.take_name} NeP code reach")
    mesh.vertices.add(take.vertex_count)
    obj = bpy.data.objects.new(mesh.name, mesh)
    obj.hide_render = obj.hide_select = True
    stream = obj.modifiers.new("Head Take Frames", "MESH_CACHE")  # as take_objects streams the head
    stream.cache_format, stream.filepath, stream.frame_start = "PC2", str(cache), settings.first_frame
    stream.interpolation = "NONE"
    settings.head.users_collection[0].objects.link(obj)
    settings.nep_reach = obj
    ensure_warp(settings)
    return obj


def radii(settings) -> np.ndarray:
    """Current control-point radii (K,) float64, metres."""
    mesh = settings.control_tracks.data
    r = np.empty(len(mesh.vertices), np.float32)
    mesh.attributes["ht_radius"].data.foreach_get("value", r)
    return r.astype(np.float64)


def set_radius(settings, index: int, radius: float) -> None:
    attr = settings.control_tracks.data.attributes["ht_radius"]
    attr.data[index].value = radius
    settings.control_tracks.data.update()


def live_offsets(settings) -> np.ndarray:
    """World offsets (K, 3) of the empties from their tracks: what has been moved, not propagated."""
    return np.array([tuple(o.location) for o in control_points(settings)], dtype=np.float64)


def take_frame(settings, scene) -> int:
    return scene.frame_current - settings.first_frame


def head_rotation(settings, depsgraph) -> np.ndarray:
    pose = settings.head_pose.evaluated_get(depsgraph)
    return np.array(pose.matrix_world, dtype=np.float64)[:3, :3]


def propagate(
    context,
    settings,
    name: str,
    start: float | None = None,
    end: float | None = None,
    ease_in: float = 0.0,
    ease_out: float = 0.0,
    radius_scale=None,
):
    """Turn the live offsets into a keyed edit over [start, end] (take frames); returns the edit."""
    offsets = live_offsets(settings)
    rotation = head_rotation(settings, context.evaluated_depsgraph_get())
    deltas = core_edits.delta_from_world(offsets, rotation)
    edit = core_edits.Edit(
        name=name,
        deltas=deltas,
        radius_scale=radius_scale,
        start=start,
        end=end,
        ease_in=ease_in,
        ease_out=ease_out,
    )
    core_edits.validate_edit(edit, len(offsets))
    if not np.abs(deltas).max() > 0 and radius_scale is None:
        raise ValueError("no control point has been moved on this frame: nothing to propagate")
    add_edit(settings, edit)
    for obj in control_points(settings):
        obj.location = (0.0, 0.0, 0.0)
    return edit


def add_edit(settings, edit: core_edits.Edit):
    """Store a core edit in Blender: its mesh, its list entry, its keyed weight, the rebuilt group."""
    taken = {e.name for e in settings.edits}
    name, n = edit.name, 2
    while name in taken:
        name, n = f"{edit.name} {n}", n + 1
    mesh = bpy.data.meshes.new(f"{settings.take_name} edit {name}")
    deltas = np.asarray(edit.deltas, np.float32)
    mesh.vertices.add(len(deltas))
    mesh.vertices.foreach_set("co", deltas.ravel())
    scale = (
        np.ones(len(deltas), np.float32)
        if edit.radius_scale is None
        else np.asarray(edit.radius_scale, np.float32)
    )
    mesh.attributes.new("ht_radius_scale", "FLOAT", "POINT").data.foreach_set("value", scale)
    mesh.update()
    obj = bpy.data.objects.new(mesh.name, mesh)
    obj.hide_render = obj.hide_select = True
    obj.hide_viewport = True  # head-space deltas: meaningless to look at, read by the modifier
    for coll in settings.head.users_collection:
        coll.objects.link(obj)
    item = settings.edits.add()
    item.name = name
    item.object = obj
    item.start = -1 if edit.start is None else edit.start
    item.end = -1 if edit.end is None else edit.end
    item.ease_in, item.ease_out = edit.ease_in, edit.ease_out
    ensure_warp(settings)
    key_weight(settings, item, core_edits.weight_keys(edit, settings.frame_count))
    return item


def weight_path(item) -> str:
    return f'modifiers["{warp_nodes.MODIFIER}"]["{item.socket}"]'


def key_weight(settings, item, keys) -> None:
    bag = animation.channelbag_for(settings.head, f"{settings.take_name} edits")
    shifted = [(settings.first_frame + f, v, i, e) for f, v, i, e in keys]
    animation.set_keys(bag, weight_path(item), shifted, group="Head Take Edits")


def remove_edit(settings, index: int) -> None:
    item = settings.edits[index]
    anim = settings.head.animation_data
    if anim and anim.action:
        from bpy_extras import anim_utils

        bag = anim_utils.action_get_channelbag_for_slot(anim.action, anim.action_slot)
        fc = bag.fcurves.find(weight_path(item)) if bag else None
        if fc is not None:
            bag.fcurves.remove(fc)
    obj = item.object
    settings.edits.remove(index)
    if obj is not None:
        mesh = obj.data
        bpy.data.objects.remove(obj)
        if mesh.users == 0:
            bpy.data.meshes.remove(mesh)
    ensure_warp(settings)


def edit_weights(settings, item) -> np.ndarray:
    """The edit's weight (T,) at every take frame, read from its F-curve (so hand edits count)."""
    frames = settings.first_frame + np.arange(settings.frame_count, dtype=np.float64)
    anim = settings.head.animation_data
    fc = None
    if anim and anim.action and anim.action_slot:
        from bpy_extras import anim_utils

        bag = anim_utils.action_get_channelbag_for_slot(anim.action, anim.action_slot)
        fc = bag.fcurves.find(weight_path(item)) if bag else None
    if fc is None:
        return np.full(len(frames), float(settings.head.modifiers[warp_nodes.MODIFIER][item.socket]))
    return np.array([fc.evaluate(f) for f in frames])


def core_edit_list(settings) -> list[core_edits.Edit]:
    """The take's edits as core edits, with their weights read from the F-curves."""
    out = []
    for item in settings.edits:
        mesh = item.object.data
        d = np.empty(len(mesh.vertices) * 3, np.float32)
        mesh.vertices.foreach_get("co", d)
        s = np.empty(len(mesh.vertices), np.float32)
        mesh.attributes["ht_radius_scale"].data.foreach_get("value", s)
        out.append(
            core_edits.Edit(
                name=item.name,
                deltas=d.reshape(-1, 3).astype(np.float64),
                radius_scale=s.astype(np.float64),
                muted=item.muted,
                weights=edit_weights(settings, item),
            )
        )
    return out


def bind(settings, take, frame: int) -> None:
    """Bind each head vertex to its strongest control points at take frame `frame` (bound mode)."""
    controls = take.control_point_positions(slice(frame, frame + 1))[0]
    idx, w = core_warp.bind_weights(
        take.vertices[frame],
        controls,
        radii(settings),
        settings.warp_mode,
        settings.background_weight,
        keep=warp_nodes.BOUND_KEEP,
    )
    mesh = settings.head.data
    for j in range(warp_nodes.BOUND_KEEP):
        for name, kind, values in ((f"ht_bi{j}", "INT", idx[:, j]), (f"ht_bw{j}", "FLOAT", w[:, j])):
            attr = mesh.attributes.get(name) or mesh.attributes.new(name, kind, "POINT")
            attr.data.foreach_set("value", values)
    settings.bound_frame = frame
    mesh.update()


def bake(settings, take, folder: Path, progress=None) -> Path:
    """Write the edited take (every frame warped as the modifier does) to `folder` as a take: the
    same take with the edited vertices and the name `<name>_edited`, every other field kept."""
    return run_steps(bake_steps(settings, take, folder), progress)


def bake_steps(settings, take, folder: Path):
    """bake as steps (core/steps.py): a frame a step, then the take written in the last one, so
    closing it early writes nothing. The edits are read from Blender in the first step."""
    from ..core import take as core_take
    from .stable_vertices import stable_group

    rotations, _ = pose.head_poses(take, stable=stable_group(settings.head))  # as keyed
    controls = take.control_point_positions()
    warp_frames = core_edits.apply_edits_steps(
        take.vertices,
        controls,
        radii(settings),
        rotations,
        core_edit_list(settings),
        settings.warp_mode,
        settings.background_weight,
    )
    edited = yield from part(warp_frames, 0.0, 0.95)
    # Every other field is carried as read, so one added to Take later survives a bake too.
    out = dataclasses.replace(take, name=f"{take.name}_edited", vertices=edited, folder=None)
    return core_take.write_take(out, folder)


def mirror_offsets(settings, selected: set[int]) -> int:
    """Copy the live offsets of the selected control points onto their partners, reflected."""
    names = [o.name.removeprefix("CP ") for o in control_points(settings)]
    rest = np.array([o.matrix_world.translation - o.location for o in control_points(settings)])
    partner, normal = symmetry.mirror_partners(names, rest)
    objs = control_points(settings)
    count = 0
    for i in selected:
        j = int(partner[i])
        if j == i:
            continue
        off = np.array(objs[i].location)
        objs[j].location = off - 2 * (off @ normal) * normal
        count += 1
    return count

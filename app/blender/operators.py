"""The extension's operators and its N-panel ("Blendatten" in the 3D view's sidebar): hold the
selected vertices (x/y/z), clear, grow, shrink, mirror, soft weights from a vertex group, engage
and release, correct an action over a frame range.  Each is one step of Blender's undo; a
problem is one line in Blender's report area, and the object is left engaged or not, never half
applied."""

from __future__ import annotations

import bpy
import numpy as np

from blendatten_core import Selection

from . import api
from .rig import RigError


def _active_mesh(context):
    obj = context.active_object
    return obj if obj is not None and obj.type == "MESH" else None


class _ObjectOperator(bpy.types.Operator):
    """An operator on the active mesh object: RigError and ValueError become one report line
    (and disengage where the object can no longer be solved)."""

    bl_options = {"REGISTER", "UNDO"}  # noqa: RUF012 (Blender reads a set)

    @classmethod
    def poll(cls, context):
        return _active_mesh(context) is not None

    def execute(self, context):
        obj = _active_mesh(context)
        was_edit = obj.mode == "EDIT"
        if was_edit:  # the mesh's selection flags are written back on leaving Edit Mode
            bpy.ops.object.mode_set(mode="OBJECT")
        try:
            message = self.act(context, obj)
        except (RigError, ValueError) as error:
            if obj.blendatten.engaged and isinstance(error, RigError):
                obj.blendatten.engaged = False
                error = f"{error}; disengaged"
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        finally:
            if was_edit:
                bpy.ops.object.mode_set(mode="EDIT")
        if message:
            self.report({"INFO"}, message)
        return {"FINISHED"}

    def act(self, context, obj) -> str | None:
        raise NotImplementedError


def _selected_vertices(obj) -> np.ndarray:
    flags = np.zeros(len(obj.data.vertices), dtype=bool)
    obj.data.vertices.foreach_get("select", flags)
    return np.flatnonzero(flags)


class HoldSelected(_ObjectOperator):
    """Hold the selected vertices' chosen axes (added to what is held)"""

    bl_idname = "blendatten.hold_selected"
    bl_label = "Hold selected"

    def act(self, context, obj):
        vertices = _selected_vertices(obj)
        if not vertices.size:
            raise ValueError(f"{obj.name}: select the vertices to hold (Edit Mode) first")
        axes = "".join(a for a, on in zip("xyz", obj.blendatten.hold_axes, strict=True) if on)
        if not axes:
            raise ValueError("choose at least one axis to hold")
        added = Selection.from_vertices(vertices, axes)
        api.set_held(obj, api.held(obj).union(added))
        return f"holding {api.held(obj).vertices.size} vertices"


class ClearHold(_ObjectOperator):
    """Hold nothing"""

    bl_idname = "blendatten.clear_hold"
    bl_label = "Clear"

    def act(self, context, obj):
        if obj.blendatten.engaged:
            api.release(obj)
        api.set_held(obj, Selection())
        return "holding nothing"


class GrowHold(_ObjectOperator):
    """Grow (or shrink) the held set by one ring of neighbours"""

    bl_idname = "blendatten.grow_hold"
    bl_label = "Grow"
    shrink: bpy.props.BoolProperty(name="Shrink", default=False)

    def act(self, context, obj):
        model = api.rig(obj).model
        selection = api.held(obj)
        changed = selection.shrink(model) if self.shrink else selection.grow(model)
        api.set_held(obj, changed)
        return f"holding {changed.vertices.size} vertices"


class MirrorHold(_ObjectOperator):
    """Add the mirror image of the held set (across the face's symmetry plane)"""

    bl_idname = "blendatten.mirror_hold"
    bl_label = "Mirror"

    def act(self, context, obj):
        mirrored, unmatched = api.held(obj).mirror(api.rig(obj).model)
        api.set_held(obj, mirrored)
        if unmatched.size:
            return f"{unmatched.size} held vertices have no mirror image"
        return f"holding {mirrored.vertices.size} vertices"


class HoldVertexGroup(_ObjectOperator):
    """Hold the active vertex group's vertices, its weights as the hold's soft weights"""

    bl_idname = "blendatten.hold_vertex_group"
    bl_label = "From vertex group"

    def act(self, context, obj):
        group = obj.vertex_groups.active
        if group is None:
            raise ValueError(f"{obj.name}: it has no active vertex group")
        vertices, weights = [], []
        for vertex in obj.data.vertices:
            for element in vertex.groups:
                if element.group == group.index and element.weight > 0.0:
                    vertices.append(vertex.index)
                    weights.append(min(element.weight, 1.0))
        if not vertices:
            raise ValueError(f"{obj.name}: vertex group {group.name!r} has no weighted vertices")
        axes = "".join(a for a, on in zip("xyz", obj.blendatten.hold_axes, strict=True) if on)
        api.hold(obj, vertices, axes or "xyz", weights=weights)
        return f"holding {len(vertices)} vertices of {group.name}"


class Engage(_ObjectOperator):
    """Engage: later key changes are corrected to hold the held points; again: release (the
    applied values become the requested ones)"""

    bl_idname = "blendatten.engage"
    bl_label = "Engage"

    def act(self, context, obj):
        state = obj.blendatten
        if state.engaged:
            api.release(obj)
            return "released: the corrected values are now the requested ones"
        api.engage(obj, alpha=state.alpha if state.alpha_set else None, bounds=state.bounds,
                   free=state.free.lower(), few_sliders=state.few_sliders)  # fmt: skip
        return f"engaged: holding {api.held(obj).vertices.size} vertices, a = {api.alpha(obj):.4g}"


class CorrectAction(_ObjectOperator):
    """Write the corrected values of the scene's frame range as keyframes on the shape keys"""

    bl_idname = "blendatten.correct_action"
    bl_label = "Correct action"

    def act(self, context, obj):
        scene = context.scene
        if not obj.blendatten.engaged:
            raise ValueError(f"{obj.name}: engage first: the correction holds the held points")
        frames = range(scene.frame_start, scene.frame_end + 1)
        count = api.correct_action(obj, scene, frames)
        return f"keyed the corrected values of {count} keys at {len(frames)} frames"


class BLENDATTEN_PT_panel(bpy.types.Panel):  # noqa: N801 (Blender's naming rule)
    bl_label = "Blendatten"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Blendatten"

    @classmethod
    def poll(cls, context):
        return _active_mesh(context) is not None

    def draw(self, context):
        layout = self.layout
        obj = _active_mesh(context)
        state = obj.blendatten
        if obj.data.shape_keys is None:
            layout.label(text="The mesh has no shape keys")
            return
        held = api.held(obj)
        box = layout.box()
        box.label(text=f"Held: {held.vertices.size} vertices" + (" (soft)" if held.is_soft else ""))
        box.row().prop(state, "hold_axes", text="Axes", toggle=True)
        row = box.row(align=True)
        row.operator(HoldSelected.bl_idname)
        row.operator(ClearHold.bl_idname)
        row = box.row(align=True)
        row.operator(GrowHold.bl_idname, text="Grow").shrink = False
        row.operator(GrowHold.bl_idname, text="Shrink").shrink = True
        row.operator(MirrorHold.bl_idname)
        box.operator(HoldVertexGroup.bl_idname)
        box = layout.box()
        box.operator(Engage.bl_idname, text="Release" if state.engaged else "Engage",
                     depress=state.engaged)  # fmt: skip
        row = box.row()
        row.prop(state, "alpha_set", text="")
        sub = row.row()
        sub.enabled = state.alpha_set
        sub.prop(state, "alpha")
        if not state.alpha_set and held:
            box.label(text=f"a follows the held set: {api.alpha(obj):.4g}")
        box.prop(state, "bounds")
        box.row().prop(state, "free", expand=True)
        box.prop(state, "few_sliders")
        box.operator(CorrectAction.bl_idname)
        box.label(text="Drag point: Shift+Alt+D over the mesh")
        box = layout.box()
        box.label(text="Requested" + ("  /  applied" if state.engaged else ""))
        blocks = obj.data.shape_keys.key_blocks
        for item in state.requested:
            row = box.row()
            row.prop(item, "value", text=item.name, slider=True)
            if state.engaged and item.name in blocks:
                row.label(text=f"{blocks[item.name].value:.3f}")


CLASSES = (HoldSelected, ClearHold, GrowHold, MirrorHold, HoldVertexGroup, Engage, CorrectAction,
           BLENDATTEN_PT_panel)  # fmt: skip


def pick_vertex(context, obj, mouse) -> int | None:
    """The vertex of ``obj`` nearest where the ray under ``mouse`` (region pixels) meets its
    evaluated surface, or None where it misses."""
    from bpy_extras import view3d_utils

    region, view = context.region, context.region_data
    origin = view3d_utils.region_2d_to_origin_3d(region, view, mouse)
    direction = view3d_utils.region_2d_to_vector_3d(region, view, mouse)
    to_local = obj.matrix_world.inverted()
    start = to_local @ origin
    towards = (to_local.to_3x3() @ direction).normalized()
    depsgraph = context.evaluated_depsgraph_get()
    hit, location, _, face = obj.ray_cast(start, towards, depsgraph=depsgraph)
    if not hit:
        return None
    mesh = obj.evaluated_get(depsgraph).data
    corners = mesh.polygons[face].vertices
    return min(corners, key=lambda v: (mesh.vertices[v].co - location).length)


class DragPoint(bpy.types.Operator):
    """Drag a point of the mesh: the shape keys follow (X, Y, Z: along that axis; Esc or
    right-click: cancel).  Engaged, the held points stay"""

    bl_idname = "blendatten.drag_point"
    bl_label = "Drag point"
    bl_options = {"REGISTER", "UNDO", "BLOCKING"}  # noqa: RUF012 (Blender reads a set)

    @classmethod
    def poll(cls, context):
        area = context.area
        return area is not None and area.type == "VIEW_3D" and _active_mesh(context) is not None

    def invoke(self, context, event):
        obj = _active_mesh(context)
        mouse = (event.mouse_region_x, event.mouse_region_y)
        try:
            vertex = pick_vertex(context, obj, mouse)
            if vertex is None:
                self.report({"WARNING"}, "press on the mesh to drag one of its points")
                return {"CANCELLED"}
            self.session = api.DragSession(obj, [vertex])
        except RigError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        self.obj, self.vertex, self.press, self.axis = obj, vertex, mouse, None
        depsgraph = context.evaluated_depsgraph_get()
        self.start = obj.matrix_world @ obj.evaluated_get(depsgraph).data.vertices[vertex].co
        context.window_manager.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type in {"ESC", "RIGHTMOUSE"} and event.value == "PRESS":
            self.session.cancel()
            return {"CANCELLED"}
        if event.type == "LEFTMOUSE" and event.value == "RELEASE":
            self.session.finish()
            return {"FINISHED"}
        if event.type in {"X", "Y", "Z"} and event.value == "PRESS":
            axis = "XYZ".index(event.type)
            self.axis = None if self.axis == axis else axis
        elif event.type != "MOUSEMOVE":
            return {"RUNNING_MODAL"}
        try:
            self.session.move(*self._asked(context, (event.mouse_region_x, event.mouse_region_y)))
        except RigError as error:
            self.session.cancel()
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        return {"RUNNING_MODAL"}

    def _asked(self, context, mouse):
        """(displacement by vertex, directions) in the object's local space: the cursor's
        motion in the view plane through the point, or along the chosen local axis."""
        from bpy_extras import view3d_utils
        from mathutils import Vector

        region, view = context.region, context.region_data
        now = view3d_utils.region_2d_to_location_3d(region, view, mouse, self.start)
        then = view3d_utils.region_2d_to_location_3d(region, view, self.press, self.start)
        to_local = self.obj.matrix_world.inverted().to_3x3()
        moved = to_local @ (now - then)
        if self.axis is not None:
            along = Vector((0.0, 0.0, 0.0))
            along[self.axis] = 1.0
            return {self.vertex: tuple(moved[self.axis] * along)}, (tuple(along),)
        right = (to_local @ view.view_rotation @ Vector((1.0, 0.0, 0.0))).normalized()
        up = to_local @ view.view_rotation @ Vector((0.0, 1.0, 0.0))
        up = (up - up.dot(right) * right).normalized()
        return {self.vertex: tuple(moved)}, (tuple(right), tuple(up))


#: x red, y green, z blue, all three amber (as in the posing tool), pairs their mixtures.
AXIS_COLOURS = {
    "x": (0.95, 0.25, 0.25, 1.0), "y": (0.3, 0.9, 0.3, 1.0), "z": (0.3, 0.5, 1.0, 1.0),
    "xy": (0.95, 0.85, 0.2, 1.0), "xz": (0.85, 0.35, 0.95, 1.0), "yz": (0.25, 0.9, 0.9, 1.0),
    "xyz": (1.0, 0.7, 0.15, 1.0),
}  # fmt: skip


def held_points(obj, depsgraph) -> list[tuple[tuple[float, ...], list]]:
    """The held points of ``obj`` where the view shows them (world space), one group per held
    axis set: [(colour, positions)]."""
    selection = api.held(obj)
    if not selection:
        return []
    vertex, axis = np.divmod(selection.coordinates, 3)
    masks = np.zeros(len(obj.data.vertices), dtype=np.int64)
    np.bitwise_or.at(masks, vertex, 1 << axis)
    evaluated = obj.evaluated_get(depsgraph).data
    count = len(evaluated.vertices)
    points = np.empty(3 * count, dtype=np.float32)
    evaluated.vertices.foreach_get("co", points)
    points = points.reshape(-1, 3)
    world = np.array(obj.matrix_world, dtype=np.float64)
    groups = []
    for mask in np.unique(masks[masks > 0]):
        chosen = np.flatnonzero(masks == mask)
        chosen = chosen[chosen < count]
        located = points[chosen] @ world[:3, :3].T + world[:3, 3]
        axes = "".join(a for bit, a in enumerate("xyz") if mask & (1 << bit))
        groups.append((AXIS_COLOURS[axes], located.tolist()))
    return groups


def draw_held_points() -> None:
    """The 3D view's overlay (a draw handler): each held point a dot of its axes' colour."""
    import gpu
    from gpu_extras.batch import batch_for_shader

    context = bpy.context
    depsgraph = context.evaluated_depsgraph_get()
    shader = gpu.shader.from_builtin("POINT_UNIFORM_COLOR")
    gpu.state.point_size_set(7.0)
    gpu.state.depth_test_set("LESS_EQUAL")
    for obj in context.visible_objects:
        if obj.type != "MESH" or api.HELD not in obj:
            continue
        for colour, positions in held_points(obj, depsgraph):
            batch = batch_for_shader(shader, "POINTS", {"pos": positions})
            shader.uniform_float("color", colour)
            batch.draw(shader)
    gpu.state.depth_test_set("NONE")


CLASSES = (*CLASSES, DragPoint)

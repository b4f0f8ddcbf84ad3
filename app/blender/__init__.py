"""blendatten inside Blender: hold points while shape keys move, drag points and let the keys
follow, correct keyframed animation (:mod:`.api`).  Built on ``blendatten_core``; never imports
the GL or GUI modules of the posing tool.

``register()`` adds the per-object settings (``obj.blendatten``: the requested values, engaged
or not, ``a``, the slider-range policy) and the frame-change handler that corrects keyframed
requested values at every frame; ``unregister()`` removes them.
"""

from __future__ import annotations

import bpy

from . import api, operators


class RequestedValue(bpy.types.PropertyGroup):
    """One shape key's requested value (``name`` is the key's)."""

    value: bpy.props.FloatProperty(name="Requested", soft_min=0.0, soft_max=1.0,
                                   min=-api.VALUE_LIMIT, max=api.VALUE_LIMIT,
                                   update=api.requested_changed)  # fmt: skip


class BlendattenSettings(bpy.types.PropertyGroup):
    requested: bpy.props.CollectionProperty(type=RequestedValue)
    engaged: bpy.props.BoolProperty(name="Engaged", default=False)
    alpha: bpy.props.FloatProperty(name="a", default=0.0, min=0.0)
    alpha_set: bpy.props.BoolProperty(name="a set by hand", default=False)
    bounds: bpy.props.BoolProperty(name="Keep within slider ranges", default=True)
    hold_axes: bpy.props.BoolVectorProperty(name="Held axes", size=3, default=(True, True, True),
                                            subtype="XYZ")  # fmt: skip


CLASSES = (RequestedValue, BlendattenSettings, *operators.CLASSES)


@bpy.app.handlers.persistent
def correct_frame(scene, depsgraph=None) -> None:
    """After a frame change the requested values are the animation's: correct them."""
    for obj in scene.objects:
        state = getattr(obj, "blendatten", None)
        if state is None or not state.engaged or obj.type != "MESH":
            continue
        try:
            api.apply(obj)
        except api.RigError as error:  # the mesh changed under the hold: disengage cleanly
            state.engaged = False
            print(f"blendatten: {error}; disengaged")


_overlay = None  # the 3D view's draw handler of the held points (not in background mode)
_keymaps: list = []  # (keymap, item) of "Drag point"


def register() -> None:
    global _overlay
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Object.blendatten = bpy.props.PointerProperty(type=BlendattenSettings)
    if correct_frame not in bpy.app.handlers.frame_change_post:
        bpy.app.handlers.frame_change_post.append(correct_frame)
    if not bpy.app.background:
        _overlay = bpy.types.SpaceView3D.draw_handler_add(
            operators.draw_held_points, (), "WINDOW", "POST_VIEW"
        )
    keyconfig = bpy.context.window_manager.keyconfigs.addon
    if keyconfig is not None:  # (none in background mode)
        keymap = keyconfig.keymaps.new(name="3D View", space_type="VIEW_3D")
        item = keymap.keymap_items.new(operators.DragPoint.bl_idname, "D", "PRESS", shift=True,
                                       alt=True)  # fmt: skip
        _keymaps.append((keymap, item))


def unregister() -> None:
    global _overlay
    for keymap, item in _keymaps:
        keymap.keymap_items.remove(item)
    _keymaps.clear()
    if _overlay is not None:
        bpy.types.SpaceView3D.draw_handler_remove(_overlay, "WINDOW")
        _overlay = None
    if correct_frame in bpy.app.handlers.frame_change_post:
        bpy.app.handlers.frame_change_post.remove(correct_frame)
    del bpy.types.Object.blendatten
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
    api.forget()

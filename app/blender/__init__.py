"""blendatten inside Blender: hold points while shape keys move, drag points and let the keys
follow, correct keyframed animation (:mod:`.api`).  Built on ``blendatten_core``; never imports
the GL or GUI modules of the posing tool.

``register()`` adds the per-object settings (``obj.blendatten``: the requested values, engaged
or not, ``a``, the slider-range policy), the operators and panel, the frame-change handler that
corrects keyframed requested values at every frame, the held points' overlay and the drag's
key; ``unregister()`` removes them.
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
    free: bpy.props.EnumProperty(
        name="Keys the correction may change",
        items=(("ALL", "All", "every key"),
               ("USED", "In use", "the keys away from 0 (requested or at engage)")),
        default="ALL",
    )  # fmt: skip
    few_sliders: bpy.props.BoolProperty(name="Prefer few keys", default=False)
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


@bpy.app.handlers.persistent
def forget_rigs(*_) -> None:
    """A file loaded, or an undo or redo: the objects' data may differ under the same names (a
    key's shape edited and undone), so the kept models are read again."""
    api.forget()


#: The handlers the extension adds: (list, function).
HANDLERS = (
    (bpy.app.handlers.frame_change_post, correct_frame),
    (bpy.app.handlers.load_post, forget_rigs),
    (bpy.app.handlers.undo_post, forget_rigs),
    (bpy.app.handlers.redo_post, forget_rigs),
)

_overlay = None  # the 3D view's draw handler of the held points (not in background mode)
_keymaps: list = []  # (keymap, item) of "Drag point"


def register() -> None:
    global _overlay
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Object.blendatten = bpy.props.PointerProperty(type=BlendattenSettings)
    for handlers, function in HANDLERS:
        if function not in handlers:
            handlers.append(function)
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
    for handlers, function in HANDLERS:
        if function in handlers:
            handlers.remove(function)
    del bpy.types.Object.blendatten
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
    api.forget()

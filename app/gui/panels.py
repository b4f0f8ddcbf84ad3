"""The imgui panels: sliders, attenuation, selection tools, view, status bar, help, dialogs.

Each panel sees the app as :class:`~blendatten_app.gui.interface.PanelApp`: it reads the
document and the view, changes the document only through ``app.edit(function, ...)`` (one undo
step) and the rest through the actions, ``app.set_view(...)`` and ``app.files``.  None keeps
state of its own beyond what imgui keeps (scroll, open headers).  Where panels go is
:mod:`blendatten_app.gui.windows`' table and :mod:`blendatten_app.gui.layout`'s business.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from blendatten_core.metrics import selection_influence, sliders_changed, target_overlap
from blendatten_core.model import AXES
from blendatten_core.solver import FEW_SLIDERS, HOLD_SHARE
from blendatten_core.units import UNIT_NAMES, UNITS, format_mm

from ..camera import UP_AXES
from ..gpu_pose import POSE_DEVICE_VARIABLE
from ..renderer import heat_legend_parts
from . import state as edits
from .shortcuts import MOUSE_HELP, SHORTCUTS

if TYPE_CHECKING:
    from .interface import PanelApp

ALPHA_RANGE = (1e-2, 1e6)
PINS_LISTED = 12  # pins listed one per line, each with its remove button
TOOL_TIPS = {
    "select": "click: pick a vertex (Shift adds, Ctrl removes); drag: box select",
    "brush": "paint a soft selection (Ctrl erases)",
    "drag": "press on the face and drag: the sliders follow\n"
    "X, Y, Z while dragging: along that axis; Esc: cancel\n"
    "Ctrl+click: pin or unpin a vertex (pins stay put)\n"
    "while attenuation is engaged the selection is held too",
}
SLIDER_WIDTH = 120.0
CHANGED_COLOUR = (1.0, 0.75, 0.25, 1.0)
LOCKED_COLOUR = (0.85, 0.45, 0.1, 1.0)  # a lock button's face while locked
UNLOCKED_COLOUR = (0.2, 0.22, 0.25, 1.0)


def sliders_panel(app: PanelApp, imgui, implot, title: str) -> None:
    model, state = app.posing.model, app.posing.current
    applied = app.applied
    # The window itself never scrolls: its rows scroll in a child under the filter.
    flags = imgui.WindowFlags_.no_scrollbar | imgui.WindowFlags_.no_scroll_with_mouse
    imgui.begin(title, None, flags)
    changed, text = imgui.input_text_with_hint("##filter", "filter", app.view.filter_text)
    if changed:
        app.set_view(filter_text=text)
    imgui.same_line()
    if imgui.small_button("mirror L/R"):
        app.action_mirror_pose()
    if imgui.is_item_hovered():
        imgui.set_tooltip("swap the values of left and right sliders (Shift+M)")
    rows = app.cached(
        "slider rows",
        (app.groups, app.view.filter_text, app.view.collapsed_groups),
        lambda: slider_rows(app.groups, model.names, app.view.filter_text,
                            app.view.collapsed_groups),
    )  # fmt: skip
    # Only the rows in view are built (a 1,000-target rig costs what the embedded face does).
    imgui.begin_child("slider rows")
    clipper = imgui.ListClipper()
    clipper.begin(len(rows), imgui.get_frame_height_with_spacing())
    while clipper.step():
        for row in range(clipper.display_start, clipper.display_end):
            kind, item = rows[row]
            if kind == "group":
                _group_header(app, imgui, *item)
            else:
                _slider_row(app, imgui, model, state, applied, item)
    imgui.end_child()
    imgui.end()


def slider_rows(groups, names, filter_text: str, collapsed) -> list[tuple[str, object]]:
    """The Sliders panel's rows: ("group", (title, count shown)) then, unless the group is
    collapsed, ("slider", index) for each of its sliders that the filter keeps."""
    needle = filter_text.strip().lower()
    rows = []
    for title, members in groups:
        shown = [i for i in members if needle in names[i].lower()]
        if not shown:
            continue
        rows.append(("group", (title, len(shown))))
        if title not in collapsed:
            rows.extend(("slider", i) for i in shown)
    return rows


def _group_header(app: PanelApp, imgui, title: str, count: int) -> None:
    collapsed = app.view.collapsed_groups
    imgui.set_next_item_open(title not in collapsed, imgui.Cond_.always)
    opened = imgui.collapsing_header(f"{title} ({count})###group {title}")
    if opened == (title in collapsed):
        app.set_view(collapsed_groups=collapsed ^ {title})


def _slider_row(app: PanelApp, imgui, model, state, applied, index: int) -> None:
    name = model.names[index]
    low, high = (float(v) for v in model.ranges[index])
    imgui.push_id(index)
    locked = index in state.locked
    # "L" either way, lit while locked (the Attenuation panel says "L beside a slider").
    imgui.push_style_color(imgui.Col_.button, LOCKED_COLOUR if locked else UNLOCKED_COLOUR)
    pressed = imgui.small_button("L")
    imgui.pop_style_color()
    if pressed:
        app.edit(edits.toggle_lock, index)
    if imgui.is_item_hovered():
        imgui.set_tooltip(
            "locked: attenuation never corrects this slider (click to unlock)" if locked
            else "lock: attenuation never corrects this slider"
        )  # fmt: skip
    imgui.same_line()
    imgui.set_next_item_width(SLIDER_WIDTH)
    changed, value = imgui.slider_float(f"##{name}", float(state.sliders[index]), low, high, "%.3f")
    if changed:
        app.edit(edits.set_slider, model, index, value, merge=f"slider {index}")
    if imgui.is_item_hovered() and not changed:
        imgui.set_tooltip("drag, or Ctrl+click to type a value")
    # The applied (corrected) value, where attenuation changes it visibly.
    imgui.same_line()
    correction = applied[index] - state.sliders[index]
    if state.engaged and abs(correction) >= 5e-4:
        imgui.text_colored(CHANGED_COLOUR, f"{applied[index]:6.3f}")
        if imgui.is_item_hovered():
            imgui.set_tooltip(f"applied: {applied[index]:.4f} ({correction:+.4f})")
    else:
        imgui.text_disabled("      ")
    imgui.same_line()
    if imgui.small_button("R"):
        app.edit(edits.reset_slider, model, index)
    if imgui.is_item_hovered():
        imgui.set_tooltip(f"reset to {model.default_weights[index]:g}")
    imgui.same_line()
    _slider_name(app, imgui, index, name)
    imgui.pop_id()


def _slider_name(app: PanelApp, imgui, index: int, name: str) -> None:
    """The slider's name: click to choose it (Ctrl+click: among others); over a clip, marked
    where it has a key at the playhead."""
    animation = app.posing.state.animation
    chosen = app.view.chosen_sliders
    label = name
    if animation is not None and animation.edit.keyed(index, animation.clamp(app.posing.frame)):
        label = f"{name}  [key]"
    if imgui.selectable(label, index in chosen)[0]:
        if imgui.get_io().key_ctrl:
            picked = tuple(sorted(set(chosen) ^ {index}))
        else:
            picked = () if chosen == (index,) else (index,)
        app.set_view(chosen_sliders=picked)


def attenuation_panel(app: PanelApp, imgui, implot, title: str) -> None:
    posing, state = app.posing, app.posing.current
    imgui.begin(title)
    engaged = state.engaged
    if imgui.checkbox("Engaged (E)", engaged)[0]:
        app.action_toggle_attenuation()
    if not state.selection:
        imgui.text_disabled("select the points to hold first")
    default = posing.default_alpha
    changed, alpha = imgui.slider_float(
        "a", float(posing.alpha), *ALPHA_RANGE, "%.4g", imgui.SliderFlags_.logarithmic
    )
    if changed:
        app.edit(edits.set_alpha, alpha, merge="alpha")
    imgui.same_line()
    if imgui.small_button("default"):
        app.edit(edits.set_alpha, None)
    if imgui.small_button(f"a for {100 * HOLD_SHARE:g}%"):  # (its own line: the panel is narrow)
        app.set_alpha_for_hold()
    if imgui.is_item_hovered():
        imgui.set_tooltip(
            f"the a that removes {100 * HOLD_SHARE:g}% of the selected motion of this move\n"
            "(the last drag's while it is shown, else the sliders' move)"
        )
    imgui.text_disabled(
        f"default (unselected/selected): {default:.4g}"
        + ("" if state.alpha is None else "  (set by hand)")
    )
    imgui.separator()
    imgui.text("Sliders the correction may use")
    for mode, label in (("all", "all"), ("used", "those in use")):
        if imgui.radio_button(label, state.free_mode == mode):
            app.edit(edits.set_options, free_mode=mode)
        imgui.same_line()
    imgui.new_line()
    held = posing.clip_file_sliders
    if held is not None:
        imgui.text_disabled(f"the clip is a capture: only the {int(held.sum())} sliders it holds")
    if imgui.checkbox("keep within slider ranges", state.bounds)[0]:
        app.edit(edits.set_options, bounds=not state.bounds)
    if imgui.is_item_hovered():
        imgui.set_tooltip(
            "on: corrected weights stay inside each slider's range (the default)\n"
            "off: the paper's formula as written; corrections may leave the ranges"
        )
    if imgui.checkbox("prefer few sliders", state.sparse > 0)[0]:
        app.edit(edits.set_options, sparse=0.0 if state.sparse > 0 else FEW_SLIDERS)
    if imgui.is_item_hovered():
        imgui.set_tooltip(
            "correct with as few sliders as will do (an L1 term on the correction):\n"
            "a little more selected motion stays, far fewer sliders change;\n"
            "drags too: fewer sliders follow the point, which stops a little short"
        )
    imgui.text_disabled(f"locked sliders: {len(state.locked)} (L beside a slider)")
    imgui.separator()
    metrics = posing.metrics
    grab = app.last_grab()
    dragged = None if grab is None else grab.result
    if engaged and dragged is not None and dragged.held_motion_unheld is not None:
        # A drag while engaged: the selection's motion with and without the hold (the pose is
        # the reference then, so the slider metrics below would say nothing).
        imgui.text("the drag moved the selection by")
        imgui.text(
            f"  {format_length(app, dragged.held_motion)} held, "
            f"{format_length(app, dragged.held_motion_unheld)} without the hold"
        )
    elif engaged and metrics is not None:
        imgui.text(
            f"selected motion {format_length(app, metrics.selected_motion_before)} -> "
            f"{format_length(app, metrics.selected_motion_after)} "
            f"({100 * metrics.selected_motion_removed:.0f}% removed)"
        )
        if imgui.is_item_hovered():
            tip = "the furthest held point's motion along its held axes, as asked -> as applied"
            if state.selection.is_soft:
                tip += (
                    "\nthe solve weighs each point by its selection weight: "
                    f"{100 * metrics.weighted_rss_removed:.0f}% of the weighted motion removed"
                )
            imgui.set_tooltip(tip)
        imgui.text(f"rest of the move deviates: {100 * metrics.unselected_deviation:.1f}%")
        changed = sliders_changed(state.sliders, posing.applied())
        imgui.text(f"sliders the correction changes: {changed}")
    elif engaged and not posing.ready:
        imgui.text_wrapped("preparing the rig for attenuation: the sliders are shown as they are")
    elif engaged and posing.status is not None:
        imgui.text_wrapped(posing.status.message)
    else:
        imgui.text_disabled("engage to hold the selection")
    imgui.end()


def selection_panel(app: PanelApp, imgui, implot, title: str) -> None:
    state = app.posing.state
    imgui.begin(title)
    selection = state.selection
    imgui.text(
        f"{selection.vertices.size} vertices, {len(selection)} coordinates"
        + (", soft" if selection.is_soft else "")
    )
    imgui.text("axes for new selections:")
    for axis in AXES:
        imgui.same_line()
        if imgui.checkbox(f"{axis.upper()}##new", axis in state.new_axes)[0]:
            app.edit(edits.toggle_new_axis, axis)
    view = app.view
    imgui.text("tool:")
    for tool, label in (("select", "select"), ("brush", "brush (B)"), ("drag", "drag (D)")):
        imgui.same_line()
        if imgui.radio_button(label, view.tool == tool) and view.tool != tool:
            app.action_tool(tool)
        if imgui.is_item_hovered():
            imgui.set_tooltip(TOOL_TIPS[tool])
    if view.tool == "drag":
        drag_tool_section(app, imgui)
    if view.brush:
        face_mm = float(app.to_mm(app.posing.model.moved_span))
        changed, radius_mm = imgui.slider_float(
            "radius (mm)",
            float(app.to_mm(view.brush_radius)),
            max(0.005 * face_mm, 0.1),
            0.3 * face_mm,
            "%.1f",
            imgui.SliderFlags_.logarithmic,
        )
        if changed:
            app.set_view(brush_radius=app.from_mm(radius_mm))
        changed, strength = imgui.slider_float("strength", view.brush_strength, 0.05, 1.0, "%.2f")
        if changed:
            app.set_view(brush_strength=strength)
    for operation in ("grow", "shrink", "mirror", "invert", "clear"):
        if imgui.button(operation):
            getattr(app, f"action_{operation}_selection")()
        imgui.same_line()
    imgui.new_line()
    vertex = app.last_picked
    if vertex is not None and vertex in set(selection.vertices.tolist()):
        imgui.separator()
        axes = selection.axes_of(vertex)
        imgui.text(f"vertex {vertex}: held axes")
        for axis in AXES:
            imgui.same_line()
            if imgui.checkbox(f"{axis.upper()}##vertex", axis in axes)[0]:
                new = "".join(a for a in AXES if (a in axes) != (a == axis))
                weight = float(
                    selection.weights[np.searchsorted(selection.coordinates, 3 * vertex)]
                )
                app.edit(edits.set_vertex_axes, vertex, new, weight)
    imgui.end()


def drag_tool_section(app: PanelApp, imgui) -> None:
    """The drag tool's last drag in numbers, and the pins (listed, each removable)."""
    view = app.view
    imgui.text("sliders that follow:")
    for prior, label in (("local", "the region's own"), ("plain", "all alike")):
        imgui.same_line()
        if imgui.radio_button(f"{label}##prior", view.drag_prior == prior):
            app.set_view(drag_prior=prior)
    if imgui.is_item_hovered():
        imgui.set_tooltip(
            "the region's own: prefer the targets whose motion is the dragged point's\n"
            "(not the jaw or a mouth shift for a corner), and sliders already in use;\n"
            "all alike: every slider costs the same (Lewis and Anjyo)"
        )
    if imgui.checkbox("X-mirror", view.drag_mirror)[0]:
        app.set_view(drag_mirror=not view.drag_mirror)
    if imgui.is_item_hovered():
        imgui.set_tooltip("the point's mirror image follows the mirrored drag")
    grab = app.last_grab()
    if grab is not None:
        result = grab.result
        imgui.text(
            f"gap to the cursor {format_length(app, result.reach_errors[0])}, "
            f"{result.sliders_changed} sliders moved"
        )
    pins = app.posing.state.pins
    imgui.text(f"pins: {len(pins)}" + ("" if pins else " (Ctrl+click a vertex to pin it)"))
    if pins:
        imgui.same_line()
        if imgui.small_button("clear pins"):
            app.action_clear_pins()
    for vertex in pins[:PINS_LISTED]:
        imgui.bullet_text(f"vertex {vertex}")
        imgui.same_line()
        if imgui.small_button(f"unpin##{vertex}"):
            app.edit(edits.toggle_pin, vertex)
    if len(pins) > PINS_LISTED:
        imgui.text_disabled(f"and {len(pins) - PINS_LISTED} more")


def format_length(app: PanelApp, length: float) -> str:
    return format_mm(length, app.view.units)


def view_panel(app: PanelApp, imgui, implot, title: str) -> None:
    imgui.begin(title)
    views = (
        ("Front (1)", "front"),
        ("Left", "left"),
        ("Right (3)", "right"),
        ("3/4 (2)", "three-quarter"),
    )
    for label, view in views:
        if imgui.small_button(label):
            app.action_view(view)
        imgui.same_line()
    imgui.new_line()
    if imgui.small_button("Frame face (Shift+F)"):
        app.action_frame_face()
    imgui.same_line()
    if imgui.small_button("all (A)"):
        app.action_frame_all()
    imgui.same_line()
    if imgui.small_button("selection (F)"):
        app.action_frame_selection()
    toggles = (
        ("wireframe (4)", "wireframe"),
        ("heat map (H)", "heat_map"),
        ("split view (S)", "split"),
        ("ghost (O)", "ghost"),
        ("plots (I)", "show_interference"),
        ("zoom to mouse", "zoom_to_mouse"),
    )
    for number, (label, setting) in enumerate(toggles):
        if imgui.checkbox(label, getattr(app.view, setting))[0]:
            app.action_toggle(setting)
        if number not in (1, 4):  # two rows, then the zoom's own
            imgui.same_line()
    imgui.new_line()
    imgui.text_disabled("hold Space: the pose without correction")
    look = app.posing.model.appearance
    if look is None or not look.drawn:
        imgui.text_disabled("shading: clay (the file gives no materials)")
    else:
        imgui.text("shading:")
        for shading, tip in (
            ("material", "the file's colours, textures and transparency"),
            ("clay", "one colour, for judging shape"),
        ):
            imgui.same_line()
            if imgui.radio_button(shading, app.view.shading == shading):
                app.set_view(shading=shading)
            if imgui.is_item_hovered():
                imgui.set_tooltip(tip)
    imgui.separator()
    imgui.set_next_item_width(90)
    if imgui.begin_combo("up axis", app.camera.up):
        for up in UP_AXES:
            if imgui.selectable(up, up == app.camera.up)[0]:
                app.set_up_axis(up)
        imgui.end_combo()
    imgui.same_line()
    imgui.set_next_item_width(90)
    view = app.view
    if imgui.begin_combo("units", view.units):
        for units in UNITS:
            if imgui.selectable(f"{units} ({UNIT_NAMES[units]})", units == view.units)[0]:
                app.set_units(units)
        imgui.end_combo()
    if imgui.is_item_hovered():
        imgui.set_tooltip(f"what the model's lengths are: {view.units_source or 'as built'}")
    parts_list(app, imgui)
    imgui.end()


def parts_list(app: PanelApp, imgui) -> None:
    """One row per mesh part: shown (drawn) and pickable (clicks, boxes and the brush reach it)."""
    parts = app.posing.model.parts
    if len(parts) < 2 or not imgui.collapsing_header(f"Parts ({len(parts)})"):
        return
    for index, part in enumerate(parts):
        imgui.push_id(f"part{index}")
        changed, visible = imgui.checkbox("shown", app.view.part_visible[index])
        if changed:
            app.set_part(index, visible=visible)
        imgui.same_line()
        changed, pickable = imgui.checkbox("pickable", app.view.part_pickable[index])
        if changed:
            app.set_part(index, pickable=pickable)
        imgui.same_line()
        imgui.text(f"{part.name} ({part.vertex_count} vertices)")
        imgui.pop_id()


def status_bar(app: PanelApp, imgui) -> None:
    """A bar along the bottom of the window (outside the dock space): timings, counts, warnings."""
    posing = app.posing
    model = posing.model
    flags = imgui.WindowFlags_
    flags = flags.no_scrollbar | flags.no_saved_settings | flags.menu_bar  # its row: a menu bar
    height = imgui.get_frame_height()
    viewport = imgui.get_main_viewport()
    if imgui.internal.begin_viewport_side_bar("##status", viewport, imgui.Dir.down, height, flags):
        if imgui.begin_menu_bar():
            selection = posing.state.selection
            timings = app.timings
            fps = timings.frames_per_second
            rate = "idle" if fps is None else f"{fps:5.1f} fps"
            timing = (
                f"solve {1000 * posing.solve_seconds:.2f} ms   "
                f"blend {1000 * timings.blend_seconds:.2f} ms ({timings.pose_device.upper()})"
            )
            if app.view.tool == "drag":
                timing += f"   drag solve {1000 * timings.drag_solve_seconds:.2f} ms"
            counts = f"{model.n_vertices} vertices   {model.n_targets} targets"
            held = f"selected {selection.vertices.size} vertices ({len(selection)} coordinates)"
            engaged = "   ATTENUATION ON" if posing.state.engaged else ""
            animation = posing.state.animation
            if animation is not None:
                playing = " playing" if app.transport.playing else ""
                engaged += f"   frame {animation.clamp(posing.frame)}/{animation.frame_count - 1}"
                engaged += playing
            imgui.text(
                f"{rate}   {timing}   {counts}   lengths in {app.view.units}   {held}{engaged}"
            )
            if imgui.is_item_hovered():
                imgui.set_tooltip(
                    f"poses blended on the {timings.pose_device.upper()}: "
                    f"{timings.pose_device_reason}\n({POSE_DEVICE_VARIABLE}=auto, gpu or cpu)"
                )
            fraction = posing.progress  # read once: the worker may finish meanwhile
            if fraction is not None:  # a big rig's Gram matrix, in the background
                imgui.same_line()
                imgui.progress_bar(fraction, (180, 0), f"preparing {100 * fraction:.0f}%")
            for busy, what in ((app.drag_preparing, "the drag"),
                               (posing.selection_preparing, "the selection")):  # fmt: skip
                if busy:  # a new hold's S^T L S and modes, a big rig's factorisation
                    imgui.same_line()
                    # (a negative fraction animates: imgui's bar for work of unknown length)
                    imgui.progress_bar(-imgui.get_time(), (180, 0), f"preparing {what}")
            if app.message:  # what the last action did, or why it did nothing
                imgui.text(f"   {app.message}")
            if app.files.warning:
                imgui.text_colored(CHANGED_COLOUR, f"   {app.files.warning}")
            problems = app.look_problems
            if problems:  # what of the look could not be drawn (an unreadable texture)
                more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
                imgui.text_colored(CHANGED_COLOUR, f"   {problems[0]}{more}")
                if imgui.is_item_hovered() and more:
                    imgui.set_tooltip("\n".join(problems))
            size = app.size_warning
            if size:
                imgui.text_colored(CHANGED_COLOUR, f"   {size}")
            imgui.end_menu_bar()
    imgui.end()


def help_window(app: PanelApp, imgui, implot, title: str) -> None:
    if not app.view.show_help:
        return
    imgui.set_next_window_pos((app.size[0] / 2 - 260, 60), imgui.Cond_.appearing)
    imgui.set_next_window_size((520, 0), imgui.Cond_.appearing)
    opened, keep = imgui.begin(title, True)
    if not keep:  # its close button
        app.set_view(show_help=False)
    if opened and imgui.begin_table("keys", 2, imgui.TableFlags_.row_bg):
        for shortcut in SHORTCUTS:
            imgui.table_next_row()
            imgui.table_next_column()
            imgui.text(shortcut.label)
            imgui.table_next_column()
            imgui.text_wrapped(shortcut.description)
        for gesture, description in MOUSE_HELP:
            imgui.table_next_row()
            imgui.table_next_column()
            imgui.text(gesture)
            imgui.table_next_column()
            imgui.text_wrapped(description)
        imgui.end_table()
    imgui.end()


def viewport_overlay(app: PanelApp, imgui) -> None:
    """What the 3D view shows over the pose: the box being dragged, the pins, the grab."""
    box_overlay(app, imgui)
    pins_overlay(app, imgui)
    grab_overlay(app, imgui)
    brush_overlay(app, imgui)
    heat_legend_overlay(app, imgui)


BRUSH_COLOUR, ERASER_COLOUR = (1.0, 1.0, 1.0, 0.8), (1.0, 0.45, 0.4, 0.9)


def brush_overlay(app: PanelApp, imgui) -> None:
    """The brush's outline under the cursor while the brush tool is on: its radius as seen at
    the view's target (red while Ctrl erases)."""
    io = imgui.get_io()
    if not app.view.brush or io.want_capture_mouse:
        return
    camera, height = app.camera, app.size[1]
    world_per_pixel = 2 * camera.distance * math.tan(math.radians(camera.fov_y) / 2) / height
    radius = app.view.brush_radius / max(world_per_pixel, 1e-300)
    if not math.isfinite(radius) or not math.isfinite(io.mouse_pos.x):
        return
    colour = ERASER_COLOUR if io.key_ctrl else BRUSH_COLOUR
    draw = imgui.get_foreground_draw_list()
    draw.add_circle((io.mouse_pos.x, io.mouse_pos.y), min(radius, 4 * height),
                    imgui.get_color_u32(colour), 0, 1.5)  # fmt: skip


#: The heat legend in the view: its size and distance from the view's bottom left (pixels).
LEGEND_SIZE, LEGEND_INSET = (240.0, 14.0), 16.0


def heat_legend_overlay(app: PanelApp, imgui) -> None:
    """The heat map's colour bar at the bottom left of the free view, ticked in millimetres."""
    scale = app.heat_scale
    if scale is None:
        return
    state = app.posing.state
    since = "the base layer" if state.animation is not None else (
        "engaging" if state.engaged else "the neutral face")  # fmt: skip
    ticks, colour_of, label = heat_legend_parts(app.posing.model, scale, since)
    draw = imgui.get_foreground_draw_list()
    (x0, _), (_, y1) = app.free_rect()
    width, height = LEGEND_SIZE
    left, top = x0 + LEGEND_INSET, y1 - LEGEND_INSET - height - 2 * imgui.get_text_line_height()
    draw.add_rect_filled((left - 6, top - 6),
                         (left + width + 6, y1 - LEGEND_INSET + 4),
                         imgui.get_color_u32((0.08, 0.08, 0.1, 0.75)), 4.0)  # fmt: skip
    steps = 24
    for step in range(steps):  # the log ramp, a band at a time
        a, b = step / steps, (step + 1) / steps
        start, end = (imgui.get_color_u32((*colour_of(t), 1.0)) for t in (a, b))
        corners = (left + a * width, top), (left + b * width, top + height)
        draw.add_rect_filled_multi_color(*corners, start, end, end, start)
    white = imgui.get_color_u32((1.0, 1.0, 1.0, 0.95))
    for position, text in ticks:
        x = left + position * width - imgui.calc_text_size(text).x * position
        draw.add_text((x, top + height + 2), white, text)
    draw.add_text((left, top + height + 2 + imgui.get_text_line_height()), white, label)


PIN_COLOUR = (1.0, 0.55, 0.1, 1.0)
HANDLE_COLOUR = (1.0, 1.0, 1.0, 1.0)
REACHED_COLOUR = (0.3, 0.9, 0.4, 1.0)
AXIS_COLOURS = ((0.95, 0.3, 0.3, 0.9), (0.4, 0.9, 0.3, 0.9), (0.35, 0.55, 1.0, 0.9))


def pins_overlay(app: PanelApp, imgui) -> None:
    """Pins as orange squares with a dark rim: unlike the selection's dots."""
    pins = app.posing.state.pins
    if not pins or not app.view.markers:
        return
    draw = imgui.get_foreground_draw_list()
    colour, rim = imgui.get_color_u32(PIN_COLOUR), imgui.get_color_u32((0.1, 0.05, 0.0, 1.0))
    points = app.shown_positions(sorted(pins)).astype(np.float64)
    for x, y in app.camera.project(points, *app.size):
        draw.add_rect_filled((x - 4, y - 4), (x + 4, y + 4), colour)
        draw.add_rect((x - 5, y - 5), (x + 5, y + 5), rim)


def grab_overlay(app: PanelApp, imgui) -> None:
    """The grab in progress: the handle (where the cursor asks the vertex to go), the point the
    vertex reached, the line between them and the gap in mm; the constraint axis."""
    grab = app.grab
    if grab is None:
        return
    draw = imgui.get_foreground_draw_list()
    project = app.camera.project
    if grab.axis is not None:
        span = app.posing.model.moved_span
        axis = np.eye(3)[grab.axis] * span
        ends = project(np.array([grab.start_point - axis, grab.start_point + axis]), *app.size)
        draw.add_line(tuple(ends[0]), tuple(ends[1]), imgui.get_color_u32(AXIS_COLOURS[grab.axis]))
    handle, reached = project(np.array([grab.handle, grab.reached]), *app.size)
    handle, reached = tuple(handle), tuple(reached)
    draw.add_line(handle, reached, imgui.get_color_u32((1.0, 1.0, 1.0, 0.6)))
    draw.add_circle_filled(reached, 4.0, imgui.get_color_u32(REACHED_COLOUR))
    draw.add_circle(handle, 6.0, imgui.get_color_u32(HANDLE_COLOUR), 0, 2.0)
    label = f"gap {format_length(app, grab.gap)}"
    if grab.axis is not None:
        label += f"   along {'XYZ'[grab.axis]}"
    draw.add_text((handle[0] + 10, handle[1] - 20), imgui.get_color_u32(HANDLE_COLOUR), label)


def box_overlay(app: PanelApp, imgui) -> None:
    box = app.selection_box
    if box is None or math.dist(box.start, box.end) < 4:
        return
    draw = imgui.get_foreground_draw_list()
    colour = imgui.get_color_u32((0.3, 0.6, 1.0, 1.0))
    fill = imgui.get_color_u32((0.3, 0.6, 1.0, 0.15))
    draw.add_rect_filled(box.start, box.end, fill)
    draw.add_rect(box.start, box.end, colour)


def menu_bar(app: PanelApp, imgui) -> None:
    if not imgui.begin_main_menu_bar():
        return
    files = app.files
    if imgui.begin_menu("File"):
        if imgui.menu_item("Open model...", "Ctrl+O", False)[0]:
            app.action_open_model()
        if imgui.menu_item("Open session...", "", False)[0]:
            files.ask_path("Open session", "session.json", files.open_session)
        recent = files.recent
        if imgui.begin_menu("Open recent", bool(recent)):
            for path in recent:
                if imgui.menu_item(path, "", False)[0]:
                    (files.open_session if path.endswith(".json") else files.open_model)(path)
            imgui.end_menu()
        imgui.separator()
        if imgui.menu_item("Save session", "Ctrl+S", False)[0]:
            files.save_session()
        if imgui.menu_item("Save session as...", "", False)[0]:
            files.ask_path("Save session", "session.json", files.save_session)
        imgui.separator()
        for label, default, action in (
            ("Load pose...", "pose.json", files.load_pose),
            ("Save pose...", "pose.json", files.save_pose),
            ("Load selection set...", "selection.json", files.load_selection),
            ("Save selection set...", "selection.json", files.save_selection),
            ("Export posed mesh...", "posed.obj", files.export_mesh),
            ("Save screenshot...", "screenshot.png", files.save_screenshot),
        ):
            if imgui.menu_item(label, "", False)[0]:
                files.ask_path(label.rstrip("."), default, action)
        imgui.separator()
        if imgui.menu_item("Quit", "Ctrl+Q", False)[0]:
            app.request_quit()
        imgui.end_menu()
    if imgui.begin_menu("Animation"):
        animation_menu(app, imgui)
        imgui.end_menu()
    if imgui.begin_menu("Help"):
        if imgui.menu_item("Shortcuts", "F1", app.view.show_help)[0]:
            app.action_toggle("show_help")
        imgui.end_menu()
    imgui.end_main_menu_bar()


def animation_menu(app: PanelApp, imgui) -> None:
    files = app.files
    if imgui.menu_item("New clip", "", False)[0]:
        app.action_new_clip()
    if imgui.menu_item("Open clip (curve, face capture, glTF)...", "", False)[0]:
        files.ask_path("Open clip", "clip.csv", files.open_clip)
    names = files.model_animations()
    if imgui.begin_menu("The rig's animations", bool(names)):
        for index, name in enumerate(names):
            if imgui.menu_item(f"{name}##{index}", "", False)[0]:
                files.open_rig_animation(index)
        imgui.end_menu()
    clip = app.posing.state.animation is not None
    if imgui.menu_item("Export animation (.glb, .csv)...", "", False, clip)[0]:
        files.ask_path("Export animation", "corrected.csv", files.export_animation)
    if imgui.menu_item("Close clip", "", False, clip)[0]:
        app.action_close_clip()


def dialogs(app: PanelApp, imgui) -> None:
    """The modal prompts: a file name, unsaved changes before quitting or opening another file,
    restoring an autosave."""
    files = app.files
    prompt = files.prompt
    if prompt is not None:
        imgui.open_popup(prompt.title)
        imgui.set_next_window_size((520, 0))
        if imgui.begin_popup_modal(prompt.title, None, imgui.WindowFlags_.always_auto_resize)[0]:
            imgui.text(prompt.label)
            imgui.set_next_item_width(480)
            if imgui.is_window_appearing():
                imgui.set_keyboard_focus_here()
            entered, text = imgui.input_text(
                "##path", prompt.text, imgui.InputTextFlags_.enter_returns_true
            )
            files.edit_prompt(text)
            if imgui.button("OK") or entered:
                imgui.close_current_popup()
                files.close_prompt(accept=True)
            imgui.same_line()
            if imgui.button("Cancel"):
                imgui.close_current_popup()
                files.close_prompt(accept=False)
            imgui.end_popup()
    question = files.question
    if question is not None:
        imgui.open_popup("Unsaved changes")
        if imgui.begin_popup_modal("Unsaved changes", None, imgui.WindowFlags_.always_auto_resize)[
            0
        ]:
            imgui.text("The session has changes that are not saved.")
            verb = question.verb
            proceed = f"{verb[0].upper()}{verb[1:]} without saving"
            for label, choice in (
                (f"Save and {verb}", "save"),
                (proceed, "discard"),
                ("Cancel", "cancel"),
            ):
                if imgui.button(label):
                    imgui.close_current_popup()
                    files.answer(choice)
                imgui.same_line()
            imgui.new_line()
            imgui.end_popup()
    orphan = files.restore_offer
    if orphan is not None:
        title = "Restore the autosaved session?"
        imgui.open_popup(title)
        if imgui.begin_popup_modal(title, None, imgui.WindowFlags_.always_auto_resize)[0]:
            more = f" ({len(files.orphans)} to look at)" if len(files.orphans) > 1 else ""
            imgui.text(f"A blendatten window did not close cleanly{more}.")
            imgui.text(f"Restore the work it {orphan.describe()}?")
            imgui.text_disabled("Later keeps it for the next start; Discard deletes it.")
            for label, action in (
                ("Restore", files.restore),
                ("Later", files.restore_later),
                ("Discard", files.discard_orphan),
            ):
                if imgui.button(label):
                    imgui.close_current_popup()
                    action()
                imgui.same_line()
            imgui.new_line()
            imgui.end_popup()


def error_popup(app: PanelApp, imgui) -> None:
    """What went wrong (a file that could not be read or written), until dismissed."""
    if not app.error:
        return
    imgui.open_popup("Error")
    if imgui.begin_popup_modal("Error", None, imgui.WindowFlags_.always_auto_resize)[0]:
        imgui.text(app.error)
        if imgui.button("OK"):
            imgui.close_current_popup()
            app.dismiss_error()
        imgui.end_popup()


INFLUENCE_BARS = 12


def interference_window(app: PanelApp, imgui, implot, title: str) -> None:
    """Which sliders move the selection (sorted bars), and how the targets overlap (a matrix
    to click: it poses that pair)."""
    if not app.view.show_interference:
        return
    model, selection = app.posing.model, app.posing.state.selection
    imgui.set_next_window_size((520, 700), imgui.Cond_.first_use_ever)
    imgui.set_next_window_pos((app.size[0] / 2 - 260, 40), imgui.Cond_.first_use_ever)
    opened, keep = imgui.begin(title, True)
    if not keep:  # its close button
        app.set_view(show_interference=False)
    if opened:
        influence = app.cached(
            "influence", (selection,), lambda: selection_influence(model, selection)
        )
        if selection and influence.max() > 0:
            order = np.argsort(-influence)[:INFLUENCE_BARS]
            values = np.asarray(app.to_mm(influence[order]), dtype=np.float64)
            imgui.text("Sliders that move the selection: its furthest point at weight 1")
            no_legend = implot.Flags_.no_legend
            if implot.begin_plot("##influence", imgui.ImVec2(-1, 24 + 18 * len(order)), no_legend):
                implot.setup_axes("mm", "", 0, implot.AxisFlags_.invert)
                ticks = [float(i) for i in range(len(order))]
                implot.setup_axis_ticks(implot.ImAxis_.y1, ticks, [model.names[i] for i in order])
                top = float(values.max()) * 1.1
                implot.setup_axes_limits(0, top, -0.6, len(order) - 0.4, imgui.Cond_.always)
                spec = implot.Spec(flags=implot.BarsFlags_.horizontal)
                implot.plot_bars("motion", values.astype(np.float64), 0.7, 0.0, spec)
                implot.end_plot()
        else:
            imgui.text_disabled("select points to see which sliders move them")
        if not app.posing.ready:  # the overlap is the Gram matrix, still being computed
            imgui.text_disabled("the target overlap follows once the rig is prepared")
            imgui.end()
            return
        overlap = app.cached("overlap", (model,), lambda: target_overlap(model))
        m = model.n_targets
        imgui.text("Target overlap (cosine of the deltas); click a cell to pose that pair")
        implot.push_colormap(implot.Colormap_.rd_bu)
        if implot.begin_plot(
            "##overlap", imgui.ImVec2(-1, -1), implot.Flags_.equal | implot.Flags_.no_legend
        ):
            flags = implot.AxisFlags_.no_tick_labels
            implot.setup_axes("", "", flags, flags)
            implot.setup_axes_limits(0, m, 0, m, imgui.Cond_.always)
            implot.plot_heatmap(
                "overlap", overlap, -1.0, 1.0, "", implot.Point(0, 0), implot.Point(m, m)
            )
            if implot.is_plot_hovered():
                mouse = implot.get_plot_mouse_pos()
                column, row = int(mouse.x), m - 1 - int(mouse.y)
                if 0 <= column < m and 0 <= row < m:
                    imgui.set_tooltip(
                        f"{model.names[row]} / {model.names[column]}: {overlap[row, column]:+.2f}"
                    )
                    if imgui.is_mouse_clicked(0):
                        app.pose_pair(row, column)
            implot.end_plot()
        implot.pop_colormap()
    imgui.end()

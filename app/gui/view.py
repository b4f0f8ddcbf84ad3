"""How the posing tool shows the model: everything the user sets that is not the document.

:class:`ViewSettings` is one immutable value, replaced through :meth:`PosingApp.set_view` (the
panels never assign attributes).  It is not undoable; sessions keep the parts of it listed by
:meth:`ViewSettings.session_fields` (with the camera, which has its own type).
"""

from __future__ import annotations

from dataclasses import dataclass

from blendatten_core import BlendshapeModel
from blendatten_core.face import eye_opening
from blendatten_core.parts import first_visible_parts, is_shell

#: The brush's default radius, as a fraction of the eye opening (the lid's travel in a blink:
#: about 10 mm on a human face, whatever else the targets move): about 5 mm.
BRUSH_EYE_FRACTION = 0.5
#: Without blink targets, as a fraction of the face (the region the targets move): about 8 mm
#: on a 20 cm face.
BRUSH_FACE_FRACTION = 0.04
#: What a press in the 3D view does: select (click, box), paint a soft selection, or drag a
#: point of the face (direct manipulation).
TOOLS = ("select", "brush", "drag")


@dataclass(frozen=True)
class Shown:
    """What the view shows beside the pose: the comparisons and overlays the View panel sets."""

    heat_map: bool = False
    wireframe: bool = False
    markers: bool = True
    shading: str = "material"  # or "clay" (app.renderer.SHADINGS)
    split: bool = False  # uncorrected left, corrected right, while engaged
    ghost: bool = False  # the uncorrected pose's wireframe over the corrected one
    uncorrected: bool = False  # the pose the sliders ask for (while Space is held)


@dataclass(frozen=True)
class ViewSettings:
    units: str = "m"  # what the model's lengths are
    units_source: str = ""
    part_visible: tuple[bool, ...] = ()
    part_pickable: tuple[bool, ...] = ()
    wireframe: bool = False
    heat_map: bool = False
    markers: bool = True  # the selection's markers
    #: "material": the file's colours, textures and transparency; "clay": one colour, for
    #: judging shape (the only one for a file without materials).
    shading: str = "material"
    split: bool = False
    ghost: bool = False
    show_interference: bool = False
    show_help: bool = False
    filter_text: str = ""  # the sliders panel's filter
    collapsed_groups: frozenset[str] = frozenset()  # the Sliders panel's groups folded away
    tool: str = "select"  # one of TOOLS
    zoom_to_mouse: bool = True  # the wheel zooms toward the cursor (else the view's centre)
    brush_radius: float = 0.01  # model units (a fraction of the face, whatever the units)
    brush_strength: float = 1.0
    #: the drag tool's prior (blendatten_core.manipulation.PRIORS) and X-mirror habit
    drag_prior: str = "local"
    drag_mirror: bool = False
    #: Sliders chosen in the Sliders panel (clicking their names): what keys act on and the
    #: Timeline's curves show.
    chosen_sliders: tuple[int, ...] = ()

    @classmethod
    def for_model(cls, model: BlendshapeModel) -> ViewSettings:
        """A newly shown model: its units, every part shown but MakeHuman's fitting helpers,
        lash-like parts not pickable."""
        return cls(
            units=model.units,
            units_source=model.units_source,
            part_visible=first_visible_parts(model),
            # Shells over the skin (lashes, ...) start unpickable: clicks reach the skin.
            part_pickable=tuple(not is_shell(part.name) for part in model.parts),
            brush_radius=default_brush_radius(model),
        )

    @property
    def brush(self) -> bool:
        return self.tool == "brush"

    def shown(self, uncorrected: bool) -> Shown:
        """What the scene draws beside the pose."""
        return Shown(
            heat_map=self.heat_map,
            wireframe=self.wireframe,
            markers=self.markers,
            shading=self.shading,
            split=self.split,
            ghost=self.ghost,
            uncorrected=uncorrected,
        )

    def session_fields(self, model: BlendshapeModel) -> dict:
        """The view as a session records it."""
        parts = [
            {"name": part.name, "visible": visible, "pickable": pickable}
            for part, visible, pickable in zip(
                model.parts, self.part_visible, self.part_pickable, strict=True
            )
        ]
        return {
            "wireframe": self.wireframe,
            "heat_map": self.heat_map,
            "shading": self.shading,
            "parts": parts,
        }


def default_brush_radius(model: BlendshapeModel) -> float:
    """The brush's first radius (model units): half the eye opening, else 4% of the face."""
    opening = eye_opening(model)
    return BRUSH_EYE_FRACTION * opening if opening else BRUSH_FACE_FRACTION * model.moved_span

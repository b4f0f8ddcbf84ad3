"""Target names in any convention, read as one: a base name, a side, and the ARKit name.

Rigs name the same shape ``eyeBlinkLeft`` (ARKit), ``eyeBlink_L``, ``eyeBlink_l``, ``eyeBlink.L``
(Blender), ``L_eyeBlink``, ``EyeBlink_Left``, ``blendShape1.eyeBlink_L`` (a Maya blendShape node)
or ``Head_eyeBlink_L`` / ``mesh_eyeBlink_L`` / ``03_eyeBlink_L`` (exporter prefixes).  The demo,
the example, slider grouping and pose mirroring all read names through :func:`parse_name`, so
they work the same on every convention.  Case and separators (``_ - . :`` and spaces) do not
matter to the base name.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import cache

#: Apple ARKit's 52 face blendshapes (ARFaceAnchor.BlendShapeLocation), the vocabulary most face
#: rigs and capture apps share.
ARKIT_NAMES = (
    "browDownLeft", "browDownRight", "browInnerUp", "browOuterUpLeft", "browOuterUpRight",
    "cheekPuff", "cheekSquintLeft", "cheekSquintRight",
    "eyeBlinkLeft", "eyeBlinkRight", "eyeLookDownLeft", "eyeLookDownRight", "eyeLookInLeft",
    "eyeLookInRight", "eyeLookOutLeft", "eyeLookOutRight", "eyeLookUpLeft", "eyeLookUpRight",
    "eyeSquintLeft", "eyeSquintRight", "eyeWideLeft", "eyeWideRight",
    "jawForward", "jawLeft", "jawOpen", "jawRight",
    "mouthClose", "mouthDimpleLeft", "mouthDimpleRight", "mouthFrownLeft", "mouthFrownRight",
    "mouthFunnel", "mouthLeft", "mouthLowerDownLeft", "mouthLowerDownRight", "mouthPressLeft",
    "mouthPressRight", "mouthPucker", "mouthRight", "mouthRollLower", "mouthRollUpper",
    "mouthShrugLower", "mouthShrugUpper", "mouthSmileLeft", "mouthSmileRight",
    "mouthStretchLeft", "mouthStretchRight", "mouthUpperUpLeft", "mouthUpperUpRight",
    "noseSneerLeft", "noseSneerRight", "tongueOut",
)  # fmt: skip

LEFT, RIGHT, CENTRE = "L", "R", ""

#: Facial regions for grouping sliders, by the start of the base name, in panel order.
REGIONS = (
    ("brow", "Brow"),
    ("eye", "Eyes"),
    ("cheek", "Cheeks"),
    ("nose", "Nose"),
    ("mouth", "Mouth"),
    ("lip", "Mouth"),
    ("jaw", "Jaw"),
    ("tongue", "Tongue"),
    ("viseme", "Visemes"),
)

# Exporter prefixes: a Maya node or namespace ("blendShape1.", "ns:"), "mesh_"/"Head_"-style mesh
# names that exporters glue on, and numbers ("03_", "12.").
_NAMESPACE = re.compile(r"[.:|]")
_NUMBER = re.compile(r"^\d+[_\-. ]+")
_MESH_PREFIX = re.compile(
    r"^(?:mesh|geo|head|face|body|bs|blendshape|shape|morph|target)[_\-. ]+", re.I
)
_SIDE_SUFFIX = re.compile(r"(?:[_\-. ]?(left|right)|[_\-. ]([lr]))$", re.I)
_SIDE_PREFIX = re.compile(r"^(?:(left|right)(?=[_\-. ]|(?-i:[A-Z]))[_\-. ]?|([lr])[_\-. ])", re.I)
_SEPARATORS = re.compile(r"[_\-. :|]+")
_SIDE_WORDS = ("l", "r", "left", "right")


@dataclass(frozen=True)
class TargetName:
    """A target name as the normaliser reads it."""

    name: str  # as the rig spells it
    base: str  # lower case, no separators: "eyeblink", "mouthsmile", "jawopen"
    side: str  # "L", "R" or "" (the character's left is L)

    @property
    def arkit(self) -> str | None:
        """The ARKit name this target stands for, or None."""
        return _arkit_index().get((self.base, self.side))

    @property
    def key(self) -> tuple[str, str]:
        return self.base, self.side


def parse_name(name: str) -> TargetName:
    """Read a target name in any of the conventions above."""
    text = _strip_prefixes(name.strip())
    side = CENTRE
    match = _SIDE_SUFFIX.search(text)
    if match and _letters(text[: match.start()]):
        word = match.group(1) or match.group(2)
        # A "left"/"right" glued on in lower case ("eyebright") is a side only where the rest is
        # a known ARKit base ("eyeblinkleft"); "Left" in camelCase ("mouthLeft") always is.
        glued = match.group(1) and text[match.start()] not in "_-. " and not word[0].isupper()
        candidate = _SEPARATORS.sub("", text[: match.start()]).lower(), word[0].upper()
        if not glued or candidate in _arkit_index():
            side = word[0].upper()
            text = text[: match.start()]
    if side == CENTRE:
        match = _SIDE_PREFIX.match(text)
        if match and _letters(text[match.end() :]):
            word = match.group(1) or match.group(2)
            side = word[0].upper()
            text = text[match.end() :]
    base = _SEPARATORS.sub("", text).lower()
    return TargetName(name, base, side)


def _strip_prefixes(text: str) -> str:
    parts = _NAMESPACE.split(text)
    if len(parts) > 1:
        # The last segment, unless it is only a side ("eyeBlink.L" in Blender's convention).
        if parts[-1].lower() in _SIDE_WORDS and len(parts) > 1:
            text = f"{parts[-2]}.{parts[-1]}"
        else:
            text = parts[-1]
    text = _NUMBER.sub("", text)
    stripped = _MESH_PREFIX.sub("", text)
    if sum(character.isalpha() for character in _SIDE_SUFFIX.sub("", stripped)) >= 3:
        text = stripped  # "head_L" keeps its name: nothing would be left of it
    return text


def _letters(text: str) -> bool:
    return any(character.isalpha() for character in text)


@cache
def _arkit_index() -> dict[tuple[str, str], str]:
    return {parse_name(name).key: name for name in ARKIT_NAMES}


def arkit_name(name: str) -> str | None:
    """The ARKit name ``name`` stands for, or None."""
    return parse_name(name).arkit


class NameIndex:
    """The targets of one rig, found by ARKit name or by (base, side), whatever the rig's
    convention.  When two targets read the same, the first one wins."""

    def __init__(self, names: Sequence[str]):
        self.names = tuple(names)
        self.parsed = tuple(parse_name(name) for name in self.names)
        self._by_key: dict[tuple[str, str], int] = {}
        for index, parsed in enumerate(self.parsed):
            self._by_key.setdefault(parsed.key, index)

    def find(self, arkit: str) -> int | None:
        """Index of the target that stands for the ARKit name ``arkit``, or None."""
        return self._by_key.get(parse_name(arkit).key)

    def find_key(self, key: tuple[str, str]) -> int | None:
        """Index of the target whose (base, side) is ``key``, or None."""
        return self._by_key.get(key)

    def find_unique(self, name: str) -> int | None:
        """Index of the one target that reads like ``name`` in any convention; None when none or
        several do (then only an exact name can choose)."""
        key = parse_name(name).key
        found = [index for index, parsed in enumerate(self.parsed) if parsed.key == key]
        return found[0] if len(found) == 1 else None

    def find_all(self, arkit_names: Iterable[str]) -> list[int] | None:
        """Indices for every name, or None if any is missing."""
        found = [self.find(name) for name in arkit_names]
        return None if any(index is None for index in found) else found

    def mirror(self, index: int) -> int | None:
        """The target on the other side (eyeBlink_L for eyeBlink_R), itself for a central one,
        or None when the rig has no counterpart."""
        parsed = self.parsed[index]
        if parsed.side == CENTRE:
            return index
        other = RIGHT if parsed.side == LEFT else LEFT
        return self._by_key.get((parsed.base, other))

    def mirror_map(self) -> list[int | None]:
        return [self.mirror(index) for index in range(len(self.names))]

    def side_pairs(self) -> list[tuple[int, int]]:
        """(left, right) indices of each target with a counterpart on the other side."""
        return [
            (index, twin)
            for index, twin in enumerate(self.mirror_map())
            if twin is not None and twin != index and self.parsed[index].side == LEFT
        ]

    @property
    def arkit_count(self) -> int:
        """How many targets read as ARKit names."""
        return sum(parsed.arkit is not None for parsed in self.parsed)


def region_of(name: str) -> str | None:
    """The facial region a target belongs to by its name ("Brow", "Eyes", ...), or None."""
    base = parse_name(name).base
    for prefix, title in REGIONS:
        if base.startswith(prefix):
            return title
    return None


def natural_key(name: str) -> tuple:
    """A sort key that reads the numbers in a name as numbers and ignores case, as a person
    would order them: ``corrective_2`` before ``corrective_10``, ``Jaw`` beside ``jaw``."""
    parts = re.split(r"(\d+)", name)
    # Text at even places, digits at odd ones, in every name: items at one place compare alike.
    words = tuple(int(part) if index % 2 else part.casefold() for index, part in enumerate(parts))
    return words, name


def slider_groups(names) -> list[tuple[str, list[int]]]:
    """Targets grouped by facial region, whatever the naming convention (else one group), each
    group in the order a person would sort the names (:func:`natural_key`)."""
    groups: dict[str, list[int]] = {title: [] for _, title in REGIONS}
    other = []
    # Taken in that order, each group is in it too.
    for index in sorted(range(len(names)), key=lambda i: natural_key(names[i])):
        region = region_of(names[index])
        if region is None:
            other.append(index)
        else:
            groups[region].append(index)
    regional = [(title, members) for title, members in groups.items() if members]
    if len(other) == len(names):
        return [("Sliders", other)]
    if other:
        regional.append(("Other", other))
    return regional

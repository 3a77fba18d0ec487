"""How character rigs name a hand's bones: the conventions `character` recognises.

A bone name reads as a side marker and a core: "thumb.01.R" is (RIGHT, "thumb.01"),
"mixamorig:RightHandIndex1" is (RIGHT, "mixamorig:HandIndex1"), "J_Bip_R_Index1" is
(RIGHT, "J_Bip_Index1"). Cores are compared by `core_key`: case, spaces, an FBX namespace
("mixamorig1:") and Mixamo's prefix turned into "mixamorig_" on export do not count, so
"thumb_01_R", "thumb_01_r" and "thumb.01.R"-style markers all match one convention entry.

Each convention lists, per part of the hand, the names of the bone that carries its rest
geometry (the deforming bone first, then fallbacks) and of the bone the animator turns
(Rigify's FK controls, Auto-Rig Pro's c_ bones; the same bone for the other rigs). A part
is "hand", "ik" (an IK hand control, no geometry) or a solver segment ("index_proximal").
Names are written with "{S}" where the side marker goes, in the convention's own style,
so refusals show the names its users know.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

from .kinematics import FINGER_SEGMENTS, THUMB_SEGMENTS
from .model import FINGERS, SIDES

_SEP = r"[._\-: ]"
_WORDS = {"RIGHT": "Right|right|RIGHT", "LEFT": "Left|left|LEFT"}
_LETTERS = {"RIGHT": "R|r", "LEFT": "L|l"}
# Where a side marker may stand; a single letter needs a separator on its inner side, so
# the "r" of "f_ring.01" or "c_ring1" is not a side.
_SIDE_PATTERNS = {side: [re.compile(p.format(w=_WORDS[side], l=_LETTERS[side], s=_SEP)) for p in (
    r"^(?P<a>.+?){s}?(?:{w})$",               # hand_right, HandRight
    r"^(?P<a>.+?){s}(?:{l})$",                # hand.R, hand_r, c_index1.r
    r"^(?:{w}){s}?(?P<b>.+)$",                # RightHand, rightIndexProximal, Right Hand
    r"^(?:{l}){s}(?P<b>.+)$",                 # R_Hand
    r"^(?P<a>.+?{s})(?:{w}){s}?(?P<b>.+)$",   # mixamorig:RightHandIndex1
    r"^(?P<a>.+?{s})(?:{l}){s}(?P<b>.+)$",    # J_Bip_R_Index1
)] for side in SIDES}
_NAMESPACE = re.compile(r"^(?:[^:]*:|mixamorig\d*_)", re.IGNORECASE)


def side_readings(name):
    """Every (side, core) a bone name can be read as: none for a name without a side marker."""
    out = []
    for side, patterns in _SIDE_PATTERNS.items():
        for pattern in patterns:
            m = pattern.match(name)
            if m:
                groups = m.groupdict()
                out.append((side, (groups.get("a") or "") + (groups.get("b") or "")))
    return out


def core_key(core):
    return _NAMESPACE.sub("", core.replace(" ", "")).lower()


@dataclass(frozen=True)
class Part:
    measured: tuple           # names with {S}, the deforming bone first
    controls: tuple | None    # names with {S}; None: the measured bone is the control; (): no control


@dataclass(frozen=True)
class Convention:
    key: str
    label: str
    sides: dict               # side -> the marker substituted for {S}
    parts: dict               # part -> Part
    posed_through: str        # how the animator poses the fingers, for the report

    def names(self, templates, side):
        return tuple(t.format(S=self.sides[side]) for t in templates)


def _finger_parts(digit_names, thumb, finger, metacarpal=None):
    """Parts of the five digits from name builders: thumb(i), finger(word, i), metacarpal(n, word).

    i counts a digit's bones from 1; n counts the fingers from 1 (index) to 4 (little).
    """
    parts = {f"thumb_{seg}": thumb(i) for i, seg in enumerate(THUMB_SEGMENTS, 1)}
    for n, (digit, word) in enumerate(zip(FINGERS, digit_names), 1):
        if metacarpal is not None:
            parts[f"{digit}_metacarpal"] = metacarpal(n, word)
        for i, seg in enumerate(FINGER_SEGMENTS[1:], 1):
            parts[f"{digit}_{seg}"] = finger(word, i)
    return parts


def _own(*names):
    return Part(tuple(names), None)


def _rigify_rig():
    def generated(name, control):
        return Part((f"DEF-{name}{{S}}", f"ORG-{name}{{S}}"), (f"{control}{{S}}",) if control else ())

    parts = _finger_parts(("index", "middle", "ring", "pinky"),
                          lambda i: generated(f"thumb.0{i}", f"thumb.0{i}"),
                          lambda w, i: generated(f"f_{w}.0{i}", f"f_{w}.0{i}"),
                          lambda n, w: generated(f"palm.0{n}", None))  # palm.R spreads them all
    parts["hand"] = generated("hand", "hand_fk")
    parts["ik"] = Part((), ("hand_ik{S}",))
    return Convention("RIGIFY_RIG", "Rigify generated rig", {"RIGHT": ".R", "LEFT": ".L"}, parts, "FK controls")


def _rigify_metarig():
    parts = _finger_parts(("index", "middle", "ring", "pinky"), lambda i: _own(f"thumb.0{i}{{S}}"),
                          lambda w, i: _own(f"f_{w}.0{i}{{S}}"), lambda n, w: _own(f"palm.0{n}{{S}}"))
    parts["hand"] = _own("hand{S}")
    return Convention("RIGIFY_METARIG", "Rigify metarig", {"RIGHT": ".R", "LEFT": ".L"}, parts, "its own bones")


def _mixamo():
    # Mixamo's fourth bones (HandIndex4) are end markers at the tips: not segments.
    parts = _finger_parts(("Index", "Middle", "Ring", "Pinky"), lambda i: _own(f"mixamorig:{{S}}HandThumb{i}"),
                          lambda w, i: _own(f"mixamorig:{{S}}Hand{w}{i}"))
    parts["hand"] = _own("mixamorig:{S}Hand")
    return Convention("MIXAMO", "Mixamo rig", {"RIGHT": "Right", "LEFT": "Left"}, parts, "its own bones")


def _unreal():
    parts = _finger_parts(("index", "middle", "ring", "pinky"), lambda i: _own(f"thumb_0{i}{{S}}"),
                          lambda w, i: _own(f"{w}_0{i}{{S}}"), lambda n, w: _own(f"{w}_metacarpal{{S}}"))
    parts["hand"] = _own("hand{S}")
    return Convention("UNREAL", "Unreal Engine / MPFB game-engine rig", {"RIGHT": "_r", "LEFT": "_l"}, parts,
                      "its own bones")


def _makehuman():
    # MakeHuman numbers the digits from the thumb (finger1) and the metacarpals from the index.
    parts = _finger_parts(("2", "3", "4", "5"), lambda i: _own(f"finger1-{i}{{S}}"),
                          lambda w, i: _own(f"finger{w}-{i}{{S}}"), lambda n, w: _own(f"metacarpal{n}{{S}}"))
    parts["hand"] = _own("wrist{S}")
    return Convention("MAKEHUMAN", "MPFB / MakeHuman default rig", {"RIGHT": ".R", "LEFT": ".L"}, parts,
                      "its own bones")


def _auto_rig_pro():
    def controlled(name):
        return Part((f"{name}{{S}}", f"c_{name}{{S}}"), (f"c_{name}{{S}}",))

    # c_thumb1_base only turns the whole thumb: its three bones are thumb1 to thumb3.
    parts = _finger_parts(("index", "middle", "ring", "pinky"), lambda i: controlled(f"thumb{i}"),
                          lambda w, i: controlled(f"{w}{i}"), lambda n, w: controlled(f"{w}1_base"))
    parts["hand"] = Part(("hand{S}", "c_hand_fk{S}"), ("c_hand_fk{S}",))
    parts["ik"] = Part((), ("c_hand_ik{S}",))
    return Convention("AUTO_RIG_PRO", "Auto-Rig Pro rig", {"RIGHT": ".r", "LEFT": ".l"}, parts, "its c_ controls")


def _humanoid(key, label, thumb_names):
    """VRM and Unity humanoid bone names; VRM 0.x (and Unity) call the thumb metacarpal Proximal."""
    words = ("Proximal", "Intermediate", "Distal")
    parts = _finger_parts(("Index", "Middle", "Ring", "Little"), lambda i: _own(f"{{S}}Thumb{thumb_names[i - 1]}"),
                          lambda w, i: _own(f"{{S}}{w}{words[i - 1]}"))
    parts["hand"] = _own("{S}Hand")
    return Convention(key, label, {"RIGHT": "right", "LEFT": "left"}, parts, "its own bones")


def _vroid():
    parts = _finger_parts(("Index", "Middle", "Ring", "Little"), lambda i: _own(f"J_Bip_{{S}}_Thumb{i}"),
                          lambda w, i: _own(f"J_Bip_{{S}}_{w}{i}"))
    parts["hand"] = _own("J_Bip_{S}_Hand")
    return Convention("VROID", "VRoid / VRM rig", {"RIGHT": "R", "LEFT": "L"}, parts, "its own bones")


# In order of preference when two conventions find as many bones: the generated Rigify rig
# also has its metarig's names (its FK controls), so it comes first.
CONVENTIONS = (
    _rigify_rig(), _rigify_metarig(), _mixamo(), _unreal(), _makehuman(), _auto_rig_pro(),
    _humanoid("VRM1", "VRM 1.0 humanoid", ("Metacarpal", "Proximal", "Distal")),
    _humanoid("VRM0", "VRM 0.x / Unity humanoid", ("Proximal", "Intermediate", "Distal")),
    _vroid(),
)

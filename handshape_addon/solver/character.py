"""Find the hand of a character's armature by the names of its bones (SPEC 12).

    bones = [RestBone.from_roll("hand.R", "forearm.R", head, tail, roll), ...]
    hand = recognise(bones, "RIGHT")
    hand.report    # "Rigify metarig, right hand: 5 digits, 15 phalanges, 4 metacarpals, ..."
    hand.measured  # {"index_proximal": "f_index.01.R", ...}: the bones whose rest pose is the hand
    hand.controls  # {"index_proximal": "f_index.01.R", ...}: the bones an animator keys

bpy-free: Blender's side reads the armature into RestBones (`blender/character.py`), and
the hand model is built from the result (`character_model.py`). A hand that cannot be used
raises CharacterError saying what is missing and under which names it was looked for.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .character_names import CONVENTIONS, Convention, core_key, side_readings
from .errors import SolverError
from .kinematics import SEGMENTS
from .model import DIGIT_WORDS, DIGITS, SIDES

# The bones a digit cannot do without; a finger's metacarpal is optional (Mixamo and the
# humanoid rigs have none, Unreal's UE4 mannequin neither).
REQUIRED = {d: ((f"{d}_metacarpal", f"{d}_proximal", f"{d}_distal") if d == "thumb" else
                (f"{d}_proximal", f"{d}_middle", f"{d}_distal")) for d in DIGITS}


class CharacterError(SolverError):
    """An armature whose hand cannot be used, with what is missing."""


@dataclass(frozen=True)
class RestBone:
    """A bone in its rest pose: head and tail, and its axes as the columns of `matrix` (X, Y
    along the bone, Z), all in one space (world or armature)."""
    name: str
    parent: str | None
    head: np.ndarray
    tail: np.ndarray
    matrix: np.ndarray

    @classmethod
    def from_roll(cls, name, parent, head, tail, roll):
        head, tail = np.asarray(head, dtype=float), np.asarray(tail, dtype=float)
        return cls(name, parent, head, tail, bone_matrix(head, tail, roll))


def bone_matrix(head, tail, roll):
    """A bone's rest axes from head, tail and roll (radians), as Blender computes them
    (vec_roll_to_mat3_normalized): the shortest rotation taking Y to the bone, then the roll
    about it."""
    y = np.asarray(tail, dtype=float) - np.asarray(head, dtype=float)
    y = y / np.linalg.norm(y)
    x, yy, z = y
    theta = 1.0 + yy
    theta_alt = x * x + z * z
    if theta > 6.1e-3 or theta_alt > 2.5e-4 ** 2:
        if theta <= 6.1e-3:  # near -Y the sum loses precision: its series in x and z
            theta = theta_alt * 0.5 + theta_alt * theta_alt * 0.125
        b = np.array([[1 - x * x / theta, x, -x * z / theta],
                      [-x, yy, -z],
                      [-x * z / theta, z, 1 - z * z / theta]])
    else:
        b = np.diag([-1.0, -1.0, 1.0])
    c, s = np.cos(roll), np.sin(roll)
    k = np.array([[0.0, -z, yy], [z, 0.0, -x], [-yy, x, 0.0]])
    r = np.eye(3) * c + s * k + (1 - c) * np.outer(y, y)
    return r @ b


@dataclass(frozen=True)
class CharacterHand:
    """One hand of a character rig, found by convention; bone names only, plus their rest pose."""
    convention: str           # a character_names.CONVENTIONS key
    label: str                # "Rigify generated rig"
    side: str
    hand: str                 # the bone whose rest pose is the wrist frame
    hand_control: str | None  # the bone that turns the hand in FK
    ik_control: str | None    # the IK hand control, if the rig has one
    measured: dict            # segment -> bone carrying its rest geometry, SEGMENTS order
    controls: dict            # segment -> bone the animator turns, or None
    rest: dict                # bone name -> RestBone for every bone named above
    posed_through: str

    @property
    def digits(self):
        return tuple(d for d in DIGITS if REQUIRED[d][0] in self.measured)

    @property
    def report(self):
        phalanges = sum(1 for s in self.measured if not s.endswith("_metacarpal") or s.startswith("thumb"))
        metacarpals = len(self.measured) - phalanges
        missing = [DIGIT_WORDS[d] for d in DIGITS if d not in self.digits]
        text = (f"{self.label}, {self.side.lower()} hand: {len(self.digits)} digits"
                f"{' (no ' + ', '.join(missing) + ')' if missing else ''}, {phalanges} phalanges, "
                f"{metacarpals or 'no'} metacarpal{'' if metacarpals == 1 else 's'}, "
                f"posed through {self.posed_through}")
        return text + (f", IK hand control {self.ik_control}" if self.ik_control else "")


def _index(bones):
    """side -> core key -> the first bone read so."""
    index = {side: {} for side in SIDES}
    for bone in bones:
        for side, core in side_readings(bone.name):
            index[side].setdefault(core_key(core), bone)
    return index


def _lookup(convention, templates, side, index):
    for name in convention.names(templates, side):
        for read_side, core in side_readings(name):
            bone = index[side].get(core_key(core)) if read_side == side else None
            if bone is not None:
                return bone
    return None


def _resolve(convention, side, index):
    """part -> (measured bone or None, control bone or None) of one convention on one side."""
    out = {}
    for part, spec in convention.parts.items():
        measured = _lookup(convention, spec.measured, side, index) if spec.measured else None
        control = measured if spec.controls is None else (
            _lookup(convention, spec.controls, side, index) if spec.controls else None)
        out[part] = (measured, control)
    return out


def _digits_found(found):
    return [d for d in DIGITS if any(found[s][0] is not None for s in REQUIRED[d])]


def _best(side, index):
    """(convention, resolved parts, number of bones found) that finds most of a hand on `side`."""
    best = None
    for convention in CONVENTIONS:
        found = _resolve(convention, side, index)
        score = sum(1 for part, (bone, _) in found.items() if bone is not None and part != "ik")
        if best is None or score > best[2]:
            best = (convention, found, score)
    return best


def _looked_for(convention, part, side):
    names = convention.names(convention.parts[part].measured, side)
    return names[0] + (f" (or {', '.join(names[1:])})" if len(names) > 1 else "")


def _problems(convention: Convention, found, side):
    problems = []
    if found["hand"][0] is None:
        problems.append(f"no hand bone: looked for {_looked_for(convention, 'hand', side)}")
    present = _digits_found(found)
    for digit in ("thumb", "index"):
        if digit not in present:
            names = ", ".join(_looked_for(convention, s, side) for s in REQUIRED[digit])
            problems.append(f"no {DIGIT_WORDS[digit]}: looked for {names}")
    for digit in present:
        lost = [s for s in REQUIRED[digit] if found[s][0] is None]
        if lost:
            names = ", ".join(_looked_for(convention, s, side) for s in lost)
            problems.append(f"the {DIGIT_WORDS[digit]} has no {names} (renamed or deleted?)")
    return problems


def _examples(side):
    """"Rigify metarig (f_index.01.R); ...": each convention's index finger as its users know it."""
    labels = {}
    for convention in CONVENTIONS:
        part = convention.parts["index_proximal"]
        names = convention.names(part.controls or part.measured, side)
        labels.setdefault(names[0], []).append(convention.label)
    return "; ".join(f"{', '.join(shown)} ({name})" for name, shown in labels.items())


def recognise(bones, side) -> CharacterHand:
    """The `side` hand ('RIGHT' or 'LEFT') among `bones` (RestBones), or CharacterError."""
    if side not in SIDES:
        raise CharacterError(f"Unknown side {side!r}: use RIGHT or LEFT")
    index = _index(bones)
    convention, found, _ = _best(side, index)
    word = side.lower()
    if not _digits_found(found):
        other = SIDES[1 - SIDES.index(side)]
        other_convention, other_found, _ = _best(other, index)
        if _digits_found(other_found):
            shown = [other_found[p][0].name for p in ("hand", "index_proximal", "thumb_metacarpal")
                     if other_found[p][0] is not None]
            raise CharacterError(f"no {word} hand: the hand bones are those of a {other.lower()} hand "
                                 f"({other_convention.label}: {', '.join(shown)} ...): pick the {other.lower()} "
                                 f"side")
        hand = found["hand"][0]
        fingers = f"{hand.name} has no finger bones named" if hand else "no finger bone is named"
        raise CharacterError(f"no {word} hand of a known rig: {fingers} as in {_examples(side)}; "
                             "rename the bones after one of these rigs")
    problems = _problems(convention, found, side)
    if problems:
        raise CharacterError(f"{convention.label}, {word} hand: " + "; ".join(problems))
    measured = {s: found[s][0].name for s in SEGMENTS if s in found and found[s][0] is not None}
    controls = {s: found[s][1].name if found[s][1] is not None else None for s in measured}
    hand, hand_control = found["hand"]
    ik = found.get("ik", (None, None))[1]
    used = [hand, hand_control, ik] + [found[s][0] for s in measured] + [found[s][1] for s in measured]
    return CharacterHand(convention.key, convention.label, side, hand.name,
                         hand_control.name if hand_control else None, ik.name if ik else None, measured, controls,
                         {b.name: b for b in used if b is not None}, convention.posed_through)

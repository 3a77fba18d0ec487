"""The hand model: `rigs/*.toml` read, checked and scaled to a hand length.

Nothing from the file is evaluated: every value is checked for type, sign and range
before use, and a bad value raises `ModelError` naming the file, the key and the value.
"""
from __future__ import annotations

import functools
import hashlib
import itertools
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import MISSING, ModelError

FINGERS = ("index", "middle", "ring", "little")
DIGITS = ("thumb",) + FINGERS
DIGIT_WORDS = {"thumb": "thumb", "index": "index finger", "middle": "middle finger", "ring": "ring finger",
               "little": "little finger"}
SIDES = ("RIGHT", "LEFT")
HAND_LENGTH_RANGE = (0.05, 0.40)

DEFAULT_RIG_FILE = Path(__file__).resolve().parents[2] / "rigs" / "human_hand.toml"
MAX_FILE_BYTES = 1_000_000  # the shipped file is a few kB

FINGER_DOFS = ("abd", "mcp", "pip", "dip")
THUMB_DOFS = ("tr", "tm", "mcp", "tw", "ip")
DOF_NAMES = tuple(f"{f}_{d}" for f in FINGERS for d in FINGER_DOFS) + tuple(
    f"thumb_{d}" for d in THUMB_DOFS
)
DOF_INDEX = {name: i for i, name in enumerate(DOF_NAMES)}


@dataclass(frozen=True)
class FingerModel:
    name: str
    metacarpal_base: np.ndarray  # (3,) m in H
    mcp: np.ndarray              # (3,) m in H
    lengths: tuple               # proximal, middle, distal (m)
    radii: tuple                 # metacarpal, proximal, middle, distal skin radii (m)


@dataclass(frozen=True)
class ThumbModel:
    cmc: np.ndarray              # (3,) m in H
    base_rotation: np.ndarray    # (3, 3) thesis base frame axes in H
    tr_offset: float             # thesis L_T-1 (m)
    lengths: tuple               # metacarpal, proximal, distal (m)
    radii: tuple                 # metacarpal, proximal, distal skin radii (m)


@dataclass(frozen=True)
class HandModel:
    source: str
    hand_length: float
    side: str
    fingers: dict
    thumb: ThumbModel
    palm_half_thickness: float
    limits: np.ndarray                  # (n_dof, 2) radians, order of DOF_NAMES
    dip_per_pip: float
    mcp_difference: tuple = field(default=())  # ((finger_a, finger_b, lo, hi) radians)
    # Fingers a character's hand does not have: kept in the kinematics (every pose has all 22
    # DOFs), folded to a point inside the palm (character_hand), never a contact or keyed.
    absent: frozenset = field(default=frozenset())

    @property
    def mirror(self) -> float:
        """+1 for the right hand, -1 for the left (the sign of H's z axis)."""
        return 1.0 if self.side == "RIGHT" else -1.0

    def clamp(self, angles):
        """Angles (..., n_dof) radians clipped into the joint limits."""
        return np.clip(angles, self.limits[:, 0], self.limits[:, 1])

    def within_limits(self, angles, tol=1e-9):
        a = np.asarray(angles)
        return np.all((a >= self.limits[:, 0] - tol) & (a <= self.limits[:, 1] + tol), axis=-1)

    def couple_dip(self, angles):
        """Angles with every finger's DIP set to dip_per_pip times its PIP."""
        a = np.array(angles, dtype=float, copy=True)
        for f in FINGERS:
            a[..., DOF_INDEX[f"{f}_dip"]] = self.dip_per_pip * a[..., DOF_INDEX[f"{f}_pip"]]
        return a

    def mcp_inequalities_hold(self, angles):
        a = np.asarray(angles)
        ok = np.ones(a.shape[:-1], dtype=bool)
        for first, second, lo, hi in self.mcp_difference:
            d = a[..., DOF_INDEX[f"{first}_mcp"]] - a[..., DOF_INDEX[f"{second}_mcp"]]
            ok &= (d > lo) & (d < hi)
        return ok

    def zero_pose(self):
        return np.zeros(len(DOF_NAMES))


def rotation_xyz(degrees):
    """Rotation matrix for fixed-axis rotations about x, then y, then z (degrees)."""
    ax, ay, az = np.radians(degrees)
    cx, sx, cy, sy, cz, sz = math.cos(ax), math.sin(ax), math.cos(ay), math.sin(ay), math.cos(az), math.sin(az)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _dotted(parts):
    return "".join(f"[{p}]" if isinstance(p, int) else (f".{p}" if i else p) for i, p in enumerate(parts))


class _Reader:
    """Typed access to the parsed TOML that names the dotted key on every failure.

    Every key read is remembered, so that `check_no_unknown_keys` can refuse the rest.
    """

    def __init__(self, path, data):
        self.path, self.data = path, data
        self.read = set()  # key paths as tuples (a quoted key with a dot is one part)

    def _get(self, key):
        parts = tuple(key.split("."))
        node = self.data
        for i, part in enumerate(parts):
            if not isinstance(node, dict):
                raise ModelError(self.path, _dotted(parts[:i]), node, "expected a table")
            if part not in node:
                raise ModelError(self.path, key, MISSING, "missing")
            node = node[part]
            self.read.add(parts[:i + 1])
        return node

    def number(self, key, positive=False, nonnegative=False, at_most=None, node=MISSING):
        v = self._get(key) if node is MISSING else node
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ModelError(self.path, key, v, f"expected a number, got {type(v).__name__}")
        v = float(v)
        if not math.isfinite(v):
            raise ModelError(self.path, key, v, "expected a finite number")
        if positive and v <= 0:
            raise ModelError(self.path, key, v, "expected a positive number")
        if nonnegative and v < 0:
            raise ModelError(self.path, key, v, "expected a number >= 0")
        if at_most is not None and abs(v) > at_most:
            raise ModelError(self.path, key, v, f"expected a number of magnitude at most {at_most:g}")
        return v

    def vector(self, key, n, positive=False, at_most=None, node=MISSING):
        v = self._get(key) if node is MISSING else node
        if not isinstance(v, list) or len(v) != n:
            what = f"a list of {len(v)}" if isinstance(v, list) else type(v).__name__
            raise ModelError(self.path, key, v, f"expected a list of {n} numbers, got {what}")
        return [self.number(f"{key}[{i}]", positive=positive, at_most=at_most, node=x) for i, x in enumerate(v)]

    def table_list(self, key):
        v = self._get(key)
        if not isinstance(v, list) or not all(isinstance(x, dict) for x in v):
            raise ModelError(self.path, key, v, "expected an array of tables ([[...]])")
        return v

    def entry(self, key, index, entry, name):
        """Field `name` of the table `entry`, element `index` of the array of tables `key`."""
        parts = tuple(key.split(".")) + (index, name)
        if name not in entry:
            raise ModelError(self.path, _dotted(parts), MISSING, "missing")
        self.read.add(parts)
        return entry[name]

    def check_no_unknown_keys(self, node=None, parts=()):
        """Refuse any key the loader did not read: a typo, or something that does not belong."""
        node = self.data if node is None else node
        for name, value in node.items():
            here = parts + (name,)
            if here not in self.read:
                known = sorted(p[-1] for p in self.read if len(p) == len(here) and p[:-1] == parts
                               and isinstance(p[-1], str))
                where = f"[{_dotted(parts)}]" if parts else "the top level"
                raise ModelError(self.path, _dotted(here), value,
                                 f"unknown key: {where} has only {', '.join(known)}")
            if isinstance(value, dict):
                self.check_no_unknown_keys(value, here)
            elif isinstance(value, list) and value and all(isinstance(x, dict) for x in value):
                for i, x in enumerate(value):
                    self.check_no_unknown_keys(x, here + (i,))


def _parse(path):
    """The TOML table of a hand model file, or a ModelError that says why it is unusable."""
    try:
        if path.is_file() and path.stat().st_size > MAX_FILE_BYTES:
            raise ModelError(path, None, MISSING, f"the file is {path.stat().st_size} bytes: a hand model is "
                                                   f"a few kB (at most {MAX_FILE_BYTES})")
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ModelError(path, None, MISSING, "hand model file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelError(path, None, MISSING, f"cannot read the hand model file ({exc})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(path, None, MISSING, f"not valid TOML ({exc})") from None
    except RecursionError:
        raise ModelError(path, None, MISSING, "not valid TOML (arrays or tables nested too deeply)") from None


def _read_hand_lengths(r, hand_length):
    """(hand length in metres, the file's reference length it scales from)."""
    lo, hi = HAND_LENGTH_RANGE
    lengths_in_range = f"expected a hand length of {lo:.2f}-{hi:.2f} m"
    reference = r.number("hand.reference_length", positive=True)
    if not lo <= reference <= hi:
        raise ModelError(r.path, "hand.reference_length", reference, lengths_in_range)
    default = r.number("hand.default_length", positive=True)
    if not lo <= default <= hi:
        raise ModelError(r.path, "hand.default_length", default, lengths_in_range)
    hand_length = default if hand_length is None else float(hand_length)
    if not (math.isfinite(hand_length) and lo <= hand_length <= hi):
        raise ValueError(f"hand length {hand_length!r} m is outside {lo:.2f}-{hi:.2f} m")
    return hand_length, reference


# Positions and lengths are fractions of the hand length, radii millimetres of flesh: beyond
# these bounds a value is a mistake, not a hand.
_MAX_FRACTION, _MAX_RADIUS_MM = 1.0, 50.0


def _read_fingers(r, hl, radius_scale, palm):
    fingers = {}
    for f in FINGERS:
        k = f"fingers.{f}"
        base = np.array(r.vector(f"{k}.metacarpal_base", 3, at_most=_MAX_FRACTION)) * hl
        mcp = np.array(r.vector(f"{k}.mcp", 3, at_most=_MAX_FRACTION)) * hl
        if np.linalg.norm(mcp - base) < 1e-3 * hl:
            raise ModelError(r.path, f"{k}.mcp", r._get(f"{k}.mcp"), "must lie away from metacarpal_base")
        lengths = tuple(r.number(f"{k}.{s}", positive=True, at_most=_MAX_FRACTION) * hl
                        for s in ("proximal", "middle", "distal"))
        radii = tuple(x * radius_scale for x in r.vector(f"{k}.radius_mm", 3, positive=True, at_most=_MAX_RADIUS_MM))
        fingers[f] = FingerModel(f, base, mcp, lengths, (palm,) + radii)
    return fingers


def _read_thumb(r, hl, radius_scale):
    thumb = ThumbModel(
        cmc=np.array(r.vector("thumb.cmc", 3, at_most=_MAX_FRACTION)) * hl,
        base_rotation=rotation_xyz(r.vector("thumb.base_rotation_deg", 3, at_most=180.0)),
        tr_offset=r.number("thumb.tr_offset", nonnegative=True, at_most=_MAX_FRACTION) * hl,
        lengths=tuple(r.number(f"thumb.{s}", positive=True, at_most=_MAX_FRACTION) * hl
                      for s in ("metacarpal", "proximal", "distal")),
        radii=tuple(x * radius_scale for x in r.vector("thumb.radius_mm", 3, positive=True, at_most=_MAX_RADIUS_MM)),
    )
    if thumb.tr_offset > 0:
        raise ModelError(r.path, "thumb.tr_offset", r._get("thumb.tr_offset"),
                         "the rig puts the TR and TM axes through the CMC: use 0 and move thumb.cmc instead")
    return thumb


def _read_limits(r):
    limits = np.empty((len(DOF_NAMES), 2))
    for i, dof in enumerate(DOF_NAMES):
        a, b = r.vector(f"limits.{dof}", 2)
        if a > b:
            raise ModelError(r.path, f"limits.{dof}", [a, b], "minimum is greater than maximum")
        if a < -180 or b > 180:
            raise ModelError(r.path, f"limits.{dof}", [a, b], "limits must lie within -180..180 degrees")
        if dof.endswith("_pip") and a < 0:
            # The finger IK relies on the reach shrinking as the PIP flexes from 0.
            raise ModelError(r.path, f"limits.{dof}", [a, b], "a PIP cannot hyperextend: the minimum must be >= 0")
        limits[i] = np.radians([a, b])
    return limits


def _read_mcp_inequalities(r):
    """The thesis's MCP inequalities: one (first, second, lower, upper) per pair of neighbours."""
    path = r.path
    inequalities = []
    neighbours = list(itertools.pairwise(FINGERS))
    entries = r.table_list("coupling.mcp_difference")
    for i, entry in enumerate(entries):
        k = f"coupling.mcp_difference[{i}]"
        pair = r.entry("coupling.mcp_difference", i, entry, "fingers")
        if not (isinstance(pair, list) and len(pair) == 2 and all(isinstance(p, str) and p in FINGERS for p in pair)
                and pair[0] != pair[1]):
            raise ModelError(path, f"{k}.fingers", pair, f"expected two different fingers of {', '.join(FINGERS)}")
        if tuple(pair) not in neighbours or any((a, b) == tuple(pair) for a, b, _, _ in inequalities):
            raise ModelError(path, f"{k}.fingers", pair, "expected each pair of neighbours once, in order: "
                             + ", ".join(f"[{a}, {b}]" for a, b in neighbours))
        a, b = r.vector(f"{k}.range", 2, node=r.entry("coupling.mcp_difference", i, entry, "range"))
        if a >= b:
            raise ModelError(path, f"{k}.range", [a, b], "lower bound must be below upper bound")
        if not a < 0 < b:
            raise ModelError(path, f"{k}.range", [a, b], "must allow equal flexions: lower < 0 < upper")
        inequalities.append((pair[0], pair[1], math.radians(a), math.radians(b)))
    if len(inequalities) != len(neighbours):
        missing = [f"[{a}, {b}]" for a, b in neighbours if not any((a, b) == (x, y) for x, y, _, _ in inequalities)]
        raise ModelError(path, "coupling.mcp_difference", entries, f"missing the pairs {', '.join(missing)}")
    return tuple(inequalities)


def load_model(path=None, hand_length=None, side="RIGHT") -> HandModel:
    """Read and check a hand model file, scaled to `hand_length` metres, for one side. Every
    plan asks for its hand's model: it is parsed and checked again only when the file's bytes
    changed."""
    path = Path(path) if path else DEFAULT_RIG_FILE
    if side not in SIDES:
        raise ValueError(f"unknown side {side!r}: use one of {', '.join(SIDES)}")
    try:
        content = path.read_bytes() if path.stat().st_size <= MAX_FILE_BYTES else None
    except OSError:
        content = None
    if content is None:
        return _read_model(path, hand_length, side)  # _parse says why it cannot be read
    return _cached_model(path, hashlib.blake2b(content, digest_size=16).digest(), hand_length, side)


@functools.lru_cache(maxsize=16)
def _cached_model(path, version, hand_length, side) -> HandModel:
    model = _read_model(path, hand_length, side)
    model.limits.flags.writeable = False  # one instance serves every caller
    return model


def _read_model(path, hand_length, side) -> HandModel:
    r = _Reader(path, _parse(path))
    hl, reference = _read_hand_lengths(r, hand_length)
    radius_scale = 1e-3 * hl / reference
    palm = r.number("hand.palm_half_thickness_mm", positive=True, at_most=_MAX_RADIUS_MM) * radius_scale
    fingers = _read_fingers(r, hl, radius_scale, palm)
    thumb = _read_thumb(r, hl, radius_scale)
    limits = _read_limits(r)
    dip_per_pip = r.number("coupling.dip_per_pip", nonnegative=True)
    if dip_per_pip > 1.5:
        raise ModelError(path, "coupling.dip_per_pip", dip_per_pip, "expected a ratio between 0 and 1.5")
    inequalities = _read_mcp_inequalities(r)
    r.check_no_unknown_keys()
    return HandModel(
        source=str(path), hand_length=hl, side=side, fingers=fingers, thumb=thumb,
        palm_half_thickness=palm, limits=limits, dip_per_pip=dip_per_pip, mcp_difference=inequalities,
    )

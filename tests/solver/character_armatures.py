"""Character hands for the recogniser's tests: human proportions and the names each rig
documents, typed here from the rigs' own documentation (not from Handshape's tables).

Bone lengths after Buryanov and Kotiuk (2010), a 19 cm hand: metacarpals and phalanges in
mm. The hand stands as in a T-pose character facing -Y: the right arm along -X, palm down,
thumb forward; the left hand is its mirror image in X. Fingers rest slightly curled.
"""
import numpy as np

from handshape_addon.solver.character import RestBone

# digit: (base of the metacarpal in the hand frame (mm; x distal, y palmar, z toward the
# thumb), its direction's splay (deg, + toward the thumb), bone lengths (mm), rest curl (deg))
FINGERS = {
    "index": ((22.0, 0.0, 15.0), 8.0, (68.0, 39.8, 22.4, 15.8), (10.0, 14.0, 8.0)),
    "middle": ((22.0, 0.0, 0.0), 0.0, (64.0, 44.6, 26.3, 17.4), (10.0, 14.0, 8.0)),
    "ring": ((20.0, 0.0, -12.0), -7.0, (58.0, 41.4, 25.7, 17.3), (12.0, 16.0, 9.0)),
    "little": ((18.0, 0.0, -23.0), -14.0, (53.0, 32.7, 18.1, 16.4), (14.0, 18.0, 10.0)),
}
THUMB_CMC = (18.0, 10.0, 22.0)
THUMB_LENGTHS = (46.0, 31.6, 23.4)
THUMB_DIRECTION = (0.72, 0.38, 0.58)  # its metacarpal: distal, palmar and toward the thumb side
THUMB_CURL = (14.0, 12.0)               # deg at its MCP and IP, across the palm
WRIST = np.array([-0.72, 0.02, 1.42])
RIGHT_AXES = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, -1.0, 0.0]]).T  # hand x, y, z in world


def _rz(deg):
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(deg):
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def hand_geometry(straight=False):
    """{digit: [(head, tail, flexion axis)] metacarpal first} and the hand bone, in the hand
    frame (m); `straight`: no rest curl. The flexion axis turns a bone toward the palm
    (right-hand rule)."""
    out = {}
    for digit, (base, splay, lengths, curl) in FINGERS.items():
        curl = (0.0, 0.0, 0.0) if straight else curl
        turn = _ry(-splay)  # a turn about y takes x toward -z: minus, so + splays toward the thumb
        head = np.array(base) / 1000.0
        chain, flex = [], 0.0
        for i, length in enumerate(lengths):
            flex += curl[i - 1] if i else 0.0
            rot = turn @ _rz(flex)
            d = rot @ np.array([1.0, 0.0, 0.0])
            chain.append((head, head + d * length / 1000.0, rot @ np.array([0.0, 0.0, 1.0])))
            head = head + d * length / 1000.0
        out[digit] = chain
    head, chain = np.array(THUMB_CMC) / 1000.0, []
    d = np.array(THUMB_DIRECTION) / np.linalg.norm(THUMB_DIRECTION)
    axis = np.cross(d, np.array([0.0, 1.0, -1.0]))  # turns the thumb toward the palm's middle
    axis /= np.linalg.norm(axis)
    for i, length in enumerate(THUMB_LENGTHS):
        bend = 0.0 if straight or i == 0 else np.radians(THUMB_CURL[i - 1])
        d = d * np.cos(bend) + np.cross(axis, d) * np.sin(bend)
        chain.append((head, head + d * length / 1000.0, axis))
        head = head + d * length / 1000.0
    out["thumb"] = chain
    out["hand"] = (np.zeros(3), np.array([0.07, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]))
    return out


def to_world(side, point):
    axes = RIGHT_AXES if side == "RIGHT" else np.diag([-1.0, 1.0, 1.0]) @ RIGHT_AXES
    return WRIST * (1 if side == "RIGHT" else np.array([-1.0, 1.0, 1.0])) + axes @ point


def rest_bone(name, parent, side, head, tail, x_reference, roll_degrees=0.0):
    """A RestBone from hand-frame points; its X axis is `x_reference` made square to the bone,
    then turned by `roll_degrees` about it (as a rig's author rolls the bone). The left hand's
    bones are the right's mirrored as Blender mirrors them (Symmetrize, X-Mirror): head, tail
    and Z mirrored, X the other way round, so the same turn about X bends both the same way."""
    h, t = to_world(side, head), to_world(side, tail)
    ref = to_world(side, x_reference) - to_world(side, np.zeros(3))
    ref = ref if side == "RIGHT" else -ref
    y = (t - h) / np.linalg.norm(t - h)
    x = ref - y * (ref @ y)
    x /= np.linalg.norm(x)
    c, s = np.cos(np.radians(roll_degrees)), np.sin(np.radians(roll_degrees))
    x = c * x + s * np.cross(y, x)
    return RestBone(name, parent, h, t, np.column_stack([x, y, np.cross(x, y)]))


def side_words(side):
    r = side == "RIGHT"
    return {"R": "R" if r else "L", "r": "r" if r else "l", "Right": "Right" if r else "Left",
            "right": "right" if r else "left"}


def armature(table, side, digits=("thumb", "index", "middle", "ring", "little"), metacarpals=True, rolls=None,
             extra=(), straight=False):
    """RestBones named by `table` ({"hand": name, digit: (metacarpal or None, bones...)}, names
    with {R}, {r}, {Right} or {right} for the side), each chain parented to the one before;
    `rolls` turns a digit's bones about themselves ({digit: degrees}) away from X = flexion."""
    words = side_words(side)
    geometry = hand_geometry(straight)
    hand_name = table["hand"].format(**words)
    head, tail, axis = geometry["hand"]
    bones = [rest_bone(hand_name, None, side, head, tail, axis)]
    for digit in digits:
        names = list(table[digit])
        chain = geometry[digit]
        if digit != "thumb":
            if names[0] is None or not metacarpals:
                names, chain = names[1:], chain[1:]
        parent = hand_name
        for name, (head, tail, axis) in zip(names, chain):
            name = name.format(**words)
            bones.append(rest_bone(name, parent, side, head, tail, axis, (rolls or {}).get(digit, 0.0)))
            parent = name
    for name in extra:
        bones.append(rest_bone(name.format(**words), hand_name, side, *geometry["hand"]))
    return bones


RIGIFY_METARIG = {
    "hand": "hand.{R}",
    "thumb": ("thumb.01.{R}", "thumb.02.{R}", "thumb.03.{R}"),
    "index": ("palm.01.{R}", "f_index.01.{R}", "f_index.02.{R}", "f_index.03.{R}"),
    "middle": ("palm.02.{R}", "f_middle.01.{R}", "f_middle.02.{R}", "f_middle.03.{R}"),
    "ring": ("palm.03.{R}", "f_ring.01.{R}", "f_ring.02.{R}", "f_ring.03.{R}"),
    "little": ("palm.04.{R}", "f_pinky.01.{R}", "f_pinky.02.{R}", "f_pinky.03.{R}"),
}


def prefixed(table, prefix, metacarpals=True):
    out = {}
    for part, names in table.items():
        if part == "hand":
            out[part] = prefix + names
        else:
            out[part] = tuple(prefix + n if n is not None and (metacarpals or i or part == "thumb") else None
                              for i, n in enumerate(names))
    return out


def rigify_generated(side, **kw):
    """The generated rig's hand: DEF- and ORG- copies of the metarig, the FK controls under the
    metarig's names (no control per palm bone), the MCH- helpers and the hand controls."""
    controls = prefixed(RIGIFY_METARIG, "", metacarpals=False)
    controls["hand"] = "hand_fk.{R}"
    mch = prefixed(RIGIFY_METARIG, "MCH-", metacarpals=False)
    mch["hand"] = "MCH-hand_fk.{R}"
    return (armature(prefixed(RIGIFY_METARIG, "DEF-"), side, **kw)
            + armature(prefixed(RIGIFY_METARIG, "ORG-"), side, **kw) + armature(controls, side, **kw)
            + armature(mch, side, **kw, extra=("hand_ik.{R}", "palm.{R}")))


MIXAMO = {
    "hand": "mixamorig:{Right}Hand",
    "thumb": ("mixamorig:{Right}HandThumb1", "mixamorig:{Right}HandThumb2", "mixamorig:{Right}HandThumb3"),
    "index": (None, "mixamorig:{Right}HandIndex1", "mixamorig:{Right}HandIndex2", "mixamorig:{Right}HandIndex3"),
    "middle": (None, "mixamorig:{Right}HandMiddle1", "mixamorig:{Right}HandMiddle2", "mixamorig:{Right}HandMiddle3"),
    "ring": (None, "mixamorig:{Right}HandRing1", "mixamorig:{Right}HandRing2", "mixamorig:{Right}HandRing3"),
    "little": (None, "mixamorig:{Right}HandPinky1", "mixamorig:{Right}HandPinky2", "mixamorig:{Right}HandPinky3"),
}
MIXAMO_TIPS = tuple(f"mixamorig:{{Right}}Hand{d}4" for d in ("Thumb", "Index", "Middle", "Ring", "Pinky"))

UNREAL = {
    "hand": "hand_{r}",
    "thumb": ("thumb_01_{r}", "thumb_02_{r}", "thumb_03_{r}"),
    "index": ("index_metacarpal_{r}", "index_01_{r}", "index_02_{r}", "index_03_{r}"),
    "middle": ("middle_metacarpal_{r}", "middle_01_{r}", "middle_02_{r}", "middle_03_{r}"),
    "ring": ("ring_metacarpal_{r}", "ring_01_{r}", "ring_02_{r}", "ring_03_{r}"),
    "little": ("pinky_metacarpal_{r}", "pinky_01_{r}", "pinky_02_{r}", "pinky_03_{r}"),
}

MAKEHUMAN = {
    "hand": "wrist.{R}",
    "thumb": ("finger1-1.{R}", "finger1-2.{R}", "finger1-3.{R}"),
    "index": ("metacarpal1.{R}", "finger2-1.{R}", "finger2-2.{R}", "finger2-3.{R}"),
    "middle": ("metacarpal2.{R}", "finger3-1.{R}", "finger3-2.{R}", "finger3-3.{R}"),
    "ring": ("metacarpal3.{R}", "finger4-1.{R}", "finger4-2.{R}", "finger4-3.{R}"),
    "little": ("metacarpal4.{R}", "finger5-1.{R}", "finger5-2.{R}", "finger5-3.{R}"),
}

ARP_DEFORM = {
    "hand": "hand.{r}",
    "thumb": ("thumb1.{r}", "thumb2.{r}", "thumb3.{r}"),
    "index": ("index1_base.{r}", "index1.{r}", "index2.{r}", "index3.{r}"),
    "middle": ("middle1_base.{r}", "middle1.{r}", "middle2.{r}", "middle3.{r}"),
    "ring": ("ring1_base.{r}", "ring1.{r}", "ring2.{r}", "ring3.{r}"),
    "little": ("pinky1_base.{r}", "pinky1.{r}", "pinky2.{r}", "pinky3.{r}"),
}


def auto_rig_pro(side, **kw):
    controls = prefixed(ARP_DEFORM, "c_")
    controls["hand"] = "c_hand_fk.{r}"
    return (armature(ARP_DEFORM, side, **kw)
            + armature(controls, side, **kw, extra=("c_hand_ik.{r}", "c_thumb1_base.{r}")))


VRM1 = {
    "hand": "{right}Hand",
    "thumb": ("{right}ThumbMetacarpal", "{right}ThumbProximal", "{right}ThumbDistal"),
    "index": (None, "{right}IndexProximal", "{right}IndexIntermediate", "{right}IndexDistal"),
    "middle": (None, "{right}MiddleProximal", "{right}MiddleIntermediate", "{right}MiddleDistal"),
    "ring": (None, "{right}RingProximal", "{right}RingIntermediate", "{right}RingDistal"),
    "little": (None, "{right}LittleProximal", "{right}LittleIntermediate", "{right}LittleDistal"),
}
UNITY = {  # Unity's HumanBodyBones, also VRM 0.x: the thumb metacarpal is its "Proximal"
    "hand": "{Right}Hand",
    "thumb": ("{Right}ThumbProximal", "{Right}ThumbIntermediate", "{Right}ThumbDistal"),
    "index": (None, "{Right}IndexProximal", "{Right}IndexIntermediate", "{Right}IndexDistal"),
    "middle": (None, "{Right}MiddleProximal", "{Right}MiddleIntermediate", "{Right}MiddleDistal"),
    "ring": (None, "{Right}RingProximal", "{Right}RingIntermediate", "{Right}RingDistal"),
    "little": (None, "{Right}LittleProximal", "{Right}LittleIntermediate", "{Right}LittleDistal"),
}
VROID = {
    "hand": "J_Bip_{R}_Hand",
    "thumb": ("J_Bip_{R}_Thumb1", "J_Bip_{R}_Thumb2", "J_Bip_{R}_Thumb3"),
    "index": (None, "J_Bip_{R}_Index1", "J_Bip_{R}_Index2", "J_Bip_{R}_Index3"),
    "middle": (None, "J_Bip_{R}_Middle1", "J_Bip_{R}_Middle2", "J_Bip_{R}_Middle3"),
    "ring": (None, "J_Bip_{R}_Ring1", "J_Bip_{R}_Ring2", "J_Bip_{R}_Ring3"),
    "little": (None, "J_Bip_{R}_Little1", "J_Bip_{R}_Little2", "J_Bip_{R}_Little3"),
}

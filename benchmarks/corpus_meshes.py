"""The messy-mesh corpus of issue 11 (SPEC 10): meshes as users bring them, built in Blender.

`cases()` is the deterministic list (fixed seeds) that benchmarks/corpus.py runs and
tests/blender/test_corpus.py samples; `case.build()` makes its object in the current scene,
3-12 cm across, centred at CENTRE: in front of the palm of a new hand at the origin (the
cli's OBJECT_IN_HAND_FRAME). Modifiers (Solidify, Displace, Decimate) stay live, so the
planner reads the evaluated mesh. The generator is committed, never the meshes.
"""
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

import bpy
import numpy as np

import corpus_shapes as shapes
import new_blender

CENTRE = (0.3, 0.05, 0.0)
FORMATS = ("OBJ", "STL", "PLY", "GLTF")


@dataclass(frozen=True)
class Case:
    family: str
    variant: str
    seed: int
    size: float        # metres: the largest extent of the base mesh, before any Solidify
    recipe: object     # (rng) -> (vertices, faces, modifiers): the mesh in unit size
    reimport: str = ""  # "" or a FORMATS entry: exported and read back before grasping

    @property
    def name(self):
        return f"{self.family}/{self.variant}-{self.seed}"

    def build(self):
        """The case's object, linked to the scene's collection."""
        if not self.reimport:
            return self._make()
        suffix = "glb" if self.reimport == "GLTF" else self.reimport.lower()
        path = Path(tempfile.mkdtemp(prefix="handshape-corpus-")) / f"mesh.{suffix}"
        if self.reimport in EXPORTED_IN_A_CHILD:
            _export_in_a_child(self.name, path)
        else:
            obj = self._make()
            _export(obj, self.reimport, path)
            mesh = obj.data
            bpy.data.objects.remove(obj)
            bpy.data.meshes.remove(mesh)
        return _import(self.name, self.reimport, path)

    def _make(self):
        return _make_object(self.name, *self.recipe(np.random.default_rng(self.seed)), self.size)


def _make_object(name, verts, faces, modifiers, size):
    verts = np.asarray(verts, float)
    lo, hi = verts.min(axis=0), verts.max(axis=0)
    verts = (verts - (lo + hi) / 2) * (size / (hi - lo).max())
    mesh = bpy.data.meshes.new(name)
    # No validate(): it would merge the doubled faces and loose vertices some families are about.
    mesh.from_pydata(verts.tolist(), [], [list(f) for f in faces])
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.collection.objects.link(obj)
    obj.location = CENTRE
    for kind, settings in modifiers:
        mod = obj.modifiers.new(kind.title(), kind)
        for key, value in settings.items():
            if key == "texture":  # given as the noise scale of a Clouds texture of its own
                value = bpy.data.textures.new(f"{name} noise", "CLOUDS")
                value.noise_scale = settings["texture"]
            setattr(mod, key, value)
    bpy.context.view_layer.update()
    return obj


# Written by a new Blender (new_blender.py says why).
EXPORTED_IN_A_CHILD = ("GLTF",)


def export_case(name, path):
    """In a new Blender (`_export_in_a_child`): make case `name`'s object and write it to `path`."""
    case = next(c for c in cases() if c.name == name)
    _export(case._make(), case.reimport, str(path))


def _export_in_a_child(name, path):
    new_blender.run(f"import corpus_meshes; corpus_meshes.export_case({name!r}, {str(path)!r})")
    if not path.exists():
        raise RuntimeError(f"a new Blender wrote no file for {name}")


def _export(obj, fmt, path):
    """Write `obj` alone, modifiers applied, as `fmt`."""
    for o in bpy.context.view_layer.objects:
        o.select_set(o is obj)
    bpy.context.view_layer.objects.active = obj
    if fmt == "GLTF":
        bpy.ops.export_scene.gltf(filepath=str(path), export_format="GLB", use_selection=True, export_apply=True)
    else:
        export = getattr(bpy.ops.wm, f"{fmt.lower()}_export")
        export(filepath=str(path), export_selected_objects=True, apply_modifiers=True)


def _import(name, fmt, path):
    """The one mesh object read from `path`, named `name`."""
    before = set(bpy.data.objects)
    if fmt == "GLTF":
        bpy.ops.import_scene.gltf(filepath=str(path))
    else:
        getattr(bpy.ops.wm, f"{fmt.lower()}_import")(filepath=str(path))
    imported = [o for o in set(bpy.data.objects) - before if o.type == "MESH"]
    assert len(imported) == 1, f"{fmt} import of {name} gave {len(imported)} meshes"
    imported[0].name = name
    bpy.context.view_layer.update()
    return imported[0]


# -- damage -----------------------------------------------------------------------------------

def _compact(verts, faces):
    """Drop vertices no face uses (after faces were deleted)."""
    used = sorted({i for f in faces for i in f})
    index = {v: k for k, v in enumerate(used)}
    return np.asarray(verts)[used], [tuple(index[i] for i in f) for f in faces]


def _delete(part, drop):
    verts, faces = part
    return _compact(verts, [f for k, f in enumerate(faces) if k not in set(drop)])


def _flip(part, which):
    verts, faces = part
    return verts, [tuple(reversed(f)) if k in set(which) else f for k, f in enumerate(faces)]


def _some(rng, count, fraction):
    return set(rng.choice(count, max(1, int(round(fraction * count))), replace=False).tolist())


def _plain(part, modifiers=()):
    return part[0], part[1], list(modifiers)


# -- families: each recipe takes an rng and returns (vertices, faces, modifiers) --------------

def soup_parts(rng, count):
    """`count` convex hulls of random points along a random walk shorter than their radii, so
    that each overlaps the one before it."""
    parts, centre = [], np.zeros(3)
    for _ in range(count):
        radii = rng.uniform(0.15, 0.4, 3)
        points = centre + rng.normal(size=(int(rng.integers(8, 20)), 3)) * radii / 1.5
        parts.append(shapes.hull(points))
        centre = centre + rng.normal(size=3) * radii.min() * 0.8
    return parts


def soup(count):
    return lambda rng: _plain(shapes.joined(soup_parts(rng, count)))


def duplicate(variant):
    def recipe(rng):
        base = {"box": shapes.box((1, 0.6, 0.5)), "cylinder": shapes.cylinder(0.3, 1.0),
                "sphere": shapes.sphere(0.5)}
        if variant == "soup-part-twice":
            parts = soup_parts(rng, 4)
            return _plain(shapes.joined(parts + [parts[int(rng.integers(4))]]))
        if variant.endswith("-twice"):
            part = base[variant.split("-")[0]]
            return _plain(shapes.joined([part, part]))  # a copy in place, with its own vertices
        if variant == "unwelded-box":
            verts, faces = base["box"]
            return _plain(shapes.joined([(verts[list(f)], [tuple(range(len(f)))]) for f in faces]))
        verts, faces = base[variant.split("-")[0]]  # "-doubled-faces": the same vertices, every face twice
        return verts, faces + [f for k, f in enumerate(faces) if variant == "box-doubled-faces" or k % 2], []
    return recipe


def shell(variant):
    def recipe(rng):
        thickness = {"open-box": 0.002, "open-box-thick": 0.004, "cup": 0.0025, "cup-wide": 0.002,
                     "tube": 0.002, "pipe": 0.0015}.get(variant)
        solid = [("SOLIDIFY", {"thickness": thickness, "offset": -1.0, "use_even_offset": True})]
        if variant.startswith("open-box"):
            verts, faces = shapes.box((1, 0.8, 0.6))
            top = [k for k, f in enumerate(faces) if verts[list(f), 2].min() > 0]
            return _plain(_delete((verts, faces), top), solid)
        if variant.startswith("cup"):
            radius, height = (0.4, 1.0) if variant == "cup" else (0.5, 0.6)
            return _plain(shapes.cylinder(radius, height, 40, caps=(True, False)), solid)
        if variant in ("tube", "pipe"):
            return _plain(shapes.cylinder(0.5 if variant == "tube" else 0.12, 1.0, 32, caps=(False, False)), solid)
        if variant == "plate":
            return _plain(shapes.box((1, 0.67, 0.035)))
        return _plain(shapes.cylinder(0.5, 0.045, 48))  # a disc
    return recipe


def open_mesh(variant):
    def recipe(rng):
        if variant.startswith("box-missing"):
            part = shapes.box((1, 0.7, 0.5))
            return _plain(_delete(part, [0] if variant == "box-missing-face" else [0, 3]))
        if variant == "cylinder-missing-cap":
            return _plain(shapes.cylinder(0.35, 1.0, 32, caps=(True, False)))
        if variant == "tube-sheet":
            return _plain(shapes.cylinder(0.4, 1.0, 32, caps=(False, False)))
        part = shapes.sphere(0.5, 24)
        if variant == "sphere-holes":  # a scan with holes: a tenth of the faces gone
            return _plain(_delete(part, _some(rng, len(part[1]), 0.1)))
        lower = [k for k, f in enumerate(part[1]) if part[0][list(f), 2].mean() < 0]
        return _plain(_delete(part, lower))  # a hemisphere: one open sheet, encloses nothing
    return recipe


def flipped(variant):
    def recipe(rng):
        if variant == "soup-part-flipped":
            parts = soup_parts(rng, 5)
            parts[2] = _flip(parts[2], range(len(parts[2][1])))
            return _plain(shapes.joined(parts))
        part = {"box": shapes.box((1, 0.6, 0.4)), "sphere": shapes.sphere(0.5), "cylinder": shapes.cylinder(0.3, 1.0),
                "torus": shapes.torus(0.35, 0.15)}[variant.split("-")[0]]
        count = len(part[1])
        which = range(count) if variant.endswith("-all") else _some(rng, count, 0.3)
        return _plain(_flip(part, which))
    return recipe


def non_manifold(variant):
    """Shapes that share an edge or a vertex (welded there) or a fin on an edge."""
    def recipe(rng):
        a = shapes.box((0.5, 0.5, 0.5), (-0.25, -0.25, 0.0))
        if variant == "boxes-edge":
            parts = [a, shapes.box((0.5, 0.5, 0.5), (0.25, 0.25, 0.0))]
        elif variant == "boxes-vertex":
            parts = [shapes.box((0.5, 0.4, 0.4), (-0.25, -0.2, -0.2)), shapes.box((0.5, 0.4, 0.4), (0.25, 0.2, 0.2))]
        elif variant == "bicone":
            cone = shapes.lathe([(0, -0.5), (0.3, -0.5), (0, 0)], 24)
            parts = [cone, (cone[0] * np.array([1, 1, -1]), [f[::-1] for f in cone[1]])]
        elif variant == "box-fin":
            verts, faces = shapes.box((0.5, 0.5, 1.0))
            fin_root = [i for i, v in enumerate(verts) if v[0] > 0 and v[1] > 0]
            tips = verts[fin_root] + np.array([0.3, 0.3, 0.0])
            return (np.vstack([verts, tips]), faces + [(fin_root[0], fin_root[1], len(verts) + 1, len(verts))], [])
        else:  # three boxes in a chain, corner to corner
            parts = [shapes.box((0.4, 0.4, 0.4), (0.4 * k, 0.4 * k, 0.4 * k)) for k in range(3)]
        return _plain(_welded(shapes.joined(parts)))
    return recipe


def _welded(part):
    """Merge vertices at the same place (to 1e-9 units), so touching parts share them."""
    verts, faces = part
    keys = {}
    index = [keys.setdefault(tuple(np.round(v, 9)), len(keys)) for v in verts]
    merged = np.array(list(keys))
    return merged, [tuple(index[i] for i in f) for f in faces]


def noisy(variant):
    """Scan-like: random vertex noise or a Displace texture, then Decimate."""
    def recipe(rng):
        base = {"sphere": shapes.sphere(0.5, 64), "cylinder": _dense_cylinder(), "blob": shapes.sphere(0.5, 48),
                "box": _dense_box()}[variant.split("-")[0]]
        verts, faces = base
        if variant.endswith("-noise"):
            amount = 0.012 if not variant.startswith("blob") else 0.05
            verts = verts + rng.normal(scale=amount, size=verts.shape)
            return verts, faces, [("DECIMATE", {"ratio": 0.3})]
        return verts, faces, [("DISPLACE", {"strength": 0.004, "texture": float(rng.uniform(0.005, 0.015))}),
                              ("DECIMATE", {"ratio": 0.35})]
    return recipe


def _dense_cylinder():
    rings = [(0, -0.5)] + [(0.3 * min(1, k / 4), -0.5) for k in range(1, 4)]
    rings += [(0.3, -0.5 + k / 30) for k in range(31)] + [(0.3 * (1 - k / 4), 0.5) for k in range(1, 4)] + [(0, 0.5)]
    return shapes.lathe(rings, 48)


def _dense_box(cuts=16):
    """A box of 6 x cuts^2 quads (Displace needs vertices to move)."""
    g = np.linspace(-0.5, 0.5, cuts + 1)
    parts = []
    for axis in range(3):
        for sign in (-1, 1):
            u, v = np.meshgrid(g, g, indexing="ij")
            p = np.zeros((cuts + 1, cuts + 1, 3))
            p[..., axis], p[..., (axis + 1) % 3], p[..., (axis + 2) % 3] = sign * 0.5, u, v
            k = np.arange(cuts + 1)[:, None] * (cuts + 1) + np.arange(cuts + 1)  # grid index of (i, j)
            quads = [(k[i, j], k[i + 1, j], k[i + 1, j + 1], k[i, j + 1]) for i in range(cuts) for j in range(cuts)]
            # A patch off the origin: its signed volume says which way it faces.
            parts.append(shapes.outward(p.reshape(-1, 3) * np.array([1, 0.7, 0.5]), quads))
    verts, faces = _welded(shapes.joined(parts))
    return shapes.outward(verts, faces)


def gear(variant):
    def recipe(rng):
        teeth = {"spur-12": 12, "spur-20": 20, "coarse-8": 8, "thick-16": 16, "pinion-shaft": 10,
                 "ring-gear": 24}[variant]
        outline = shapes.gear_outline(teeth, 0.42, 0.5)
        if variant == "ring-gear":  # teeth inside a ring: the hole is toothed
            inner = shapes.gear_outline(teeth, 0.36, 0.31)
            return _plain(shapes.annulus(shapes.circle(0.5, len(inner)), inner, 0.2))
        body = shapes.prism(outline, 0.6 if variant == "thick-16" else 0.18)
        if variant == "pinion-shaft":
            return _plain(shapes.joined([body, shapes.cylinder(0.12, 1.4, 24)]))
        return _plain(body)
    return recipe


def taper(variant):
    def recipe(rng):
        if variant == "wedge":
            return _plain(shapes.prism(np.array([[0, 0], [1, 0], [0, 0.35]]), 0.6))
        profile = {"cone": [(0, 0), (0.4, 0), (0, 1)], "frustum": [(0, 0), (0.45, 0), (0.25, 0.8), (0, 0.8)],
                   "steep-frustum": [(0, 0), (0.3, 0), (0.1, 1.0), (0, 1.0)],
                   "pyramid": [(0, 0), (0.5, 0), (0, 0.8)],
                   "bottle": [(0, 0), (0.3, 0), (0.3, 0.6), (0.12, 0.8), (0.1, 1.0), (0, 1.0)],
                   "slim-bottle": [(0, 0), (0.2, 0), (0.2, 0.65), (0.07, 0.8), (0.07, 1.0), (0, 1.0)],
                   "vase": [(0, 0), (0.2, 0), (0.35, 0.3), (0.3, 0.6), (0.15, 0.85), (0.2, 1.0), (0, 1.0)]}[variant]
        return _plain(shapes.lathe(profile, 4 if variant == "pyramid" else 40))
    return recipe


def ring(variant):
    def recipe(rng):
        if variant == "thin-torus":
            return _plain(shapes.torus(0.4, 0.1))
        if variant == "fat-torus":
            return _plain(shapes.torus(0.3, 0.2))
        if variant == "washer":
            return _plain(shapes.annulus(shapes.circle(0.5, 40), shapes.circle(0.3, 40), 0.15))
        if variant == "mug":  # a thick-walled cup with a torus handle sunk into its wall
            cup = shapes.lathe([(0, 0), (0.4, 0), (0.4, 1.0), (0.35, 1.0), (0.35, 0.06), (0, 0.06)], 40)
            # The handle's tube reaches from inside the wall (0.35-0.4) out: sunk, not poking into the cup.
            handle = shapes.transformed(shapes.torus(0.25, 0.045, 24, 12), offset=(0.645, 0, 0.5),
                                        rotation_x=math.pi / 2)
            return _plain(shapes.joined([cup, handle]))
        if variant == "box-handle":
            handle = shapes.transformed(shapes.torus(0.3, 0.07, 24, 12), offset=(0, 0, 0.25), rotation_x=math.pi / 2)
            return _plain(shapes.joined([shapes.box((1, 0.6, 0.5)), handle]))
        stone = shapes.transformed(shapes.sphere(0.12, 16), offset=(0.47, 0, 0))
        return _plain(shapes.joined([shapes.torus(0.4, 0.06), stone]))  # a finger ring with a stone
    return recipe


def tiny_features(variant):
    """A big body with features a few millimetres across (at the case's size)."""
    def recipe(rng):
        if variant == "sphere-knobs":
            body = shapes.sphere(0.5, 32)
            spots = rng.normal(size=(6, 3))
            bits = [shapes.transformed(shapes.sphere(0.03, 8), offset=0.5 * d / np.linalg.norm(d)) for d in spots]
        elif variant == "box-bumps":
            body = shapes.box((1, 0.6, 0.4))
            spots = rng.uniform(-0.4, 0.4, (5, 2)) * [1, 0.6]
            bits = [shapes.box((0.025, 0.025, 0.03), (x, y, 0.21)) for x, y in spots]
        elif variant == "cylinder-fins":
            body = shapes.cylinder(0.25, 1.0, 32)
            bits = [shapes.transformed(shapes.box((0.12, 0.006, 0.8), (0.3, 0, 0)), rotation_z=k * math.pi / 2)
                    for k in range(4)]
        elif variant == "box-spikes":
            body = shapes.box((1, 0.5, 0.5))
            cone = shapes.lathe([(0, 0.2), (0.02, 0.2), (0, 0.3)], 8)
            bits = [shapes.transformed(cone, offset=(x, y, 0.05)) for x, y in rng.uniform(-0.4, 0.4, (6, 2)) * [1, 0.5]]
        else:  # a disc with a small button on top
            body = shapes.cylinder(0.5, 0.25, 48)
            bits = [shapes.transformed(shapes.cylinder(0.04, 0.04, 12), offset=(0.2, 0.1, 0.13))]
        return _plain(shapes.joined([body] + bits))
    return recipe


# (family, recipe maker, [(variant, seed, size in cm)]): sizes span 3-12 cm across the corpus.
FAMILIES = [
    ("soup", lambda v: soup(int(v.split("-")[0])),
     [("3-hulls", 0, 5), ("4-hulls", 7, 4), ("5-hulls", 1, 6), ("6-hulls", 5, 8), ("8-hulls", 2, 7),
      ("10-hulls", 6, 9), ("12-hulls", 3, 10), ("15-hulls", 4, 11)]),
    ("duplicate", duplicate, [("box-twice", 0, 6), ("cylinder-twice", 0, 9), ("soup-part-twice", 3, 6),
                              ("sphere-doubled-faces", 0, 5), ("box-doubled-faces", 0, 4), ("unwelded-box", 0, 7)]),
    ("shell", shell, [("open-box", 0, 6), ("open-box-thick", 0, 9), ("cup", 0, 9), ("cup-wide", 0, 8), ("tube", 0, 7),
                      ("pipe", 0, 10), ("plate", 0, 9), ("disc", 0, 7)]),
    ("open", open_mesh, [("box-missing-face", 0, 6), ("box-missing-two", 0, 8), ("cylinder-missing-cap", 0, 9),
                         ("sphere-holes", 1, 5), ("tube-sheet", 0, 8), ("hemisphere", 0, 6)]),
    ("flipped", flipped, [("box-all", 0, 6), ("sphere-all", 0, 5), ("cylinder-some", 2, 9), ("torus-some", 3, 8),
                          ("box-some", 4, 4), ("soup-part-flipped", 5, 7)]),
    ("nonmanifold", non_manifold, [("boxes-edge", 0, 7), ("boxes-vertex", 0, 8), ("bicone", 0, 6), ("box-fin", 0, 8),
                                   ("boxes-chain", 0, 9)]),
    ("noisy", noisy, [("sphere-noise", 0, 6), ("sphere-displace", 1, 5), ("box-displace", 2, 8),
                      ("cylinder-noise", 3, 10), ("blob-noise", 4, 7), ("cylinder-displace", 5, 9)]),
    ("gear", gear, [("spur-12", 0, 6), ("spur-20", 0, 9), ("coarse-8", 0, 5), ("thick-16", 0, 7),
                    ("pinion-shaft", 0, 8), ("ring-gear", 0, 10)]),
    ("taper", taper, [("cone", 0, 8), ("frustum", 0, 7), ("steep-frustum", 0, 10), ("pyramid", 0, 6),
                      ("bottle", 0, 12), ("slim-bottle", 0, 11), ("wedge", 0, 7), ("vase", 0, 9)]),
    ("ring", ring, [("thin-torus", 0, 6), ("fat-torus", 0, 8), ("washer", 0, 5), ("mug", 0, 10),
                    ("box-handle", 0, 9), ("stone-ring", 0, 3)]),
    ("tiny", tiny_features, [("sphere-knobs", 0, 7), ("box-bumps", 1, 10), ("cylinder-fins", 0, 9),
                             ("box-spikes", 2, 8), ("disc-button", 0, 7)]),
]
# Exported and read back in every format: a soup, a mug, a gear, a flipped box and a noisy scan.
REIMPORTED = ("soup/6-hulls-5", "ring/mug-0", "gear/spur-12-0", "flipped/box-all-0", "noisy/sphere-noise-0")


def cases():
    """Every case, in a fixed order: the families, then the re-imported ones."""
    out = [Case(family, variant, seed, size / 100, maker(variant))
           for family, maker, variants in FAMILIES for variant, seed, size in variants]
    by_name = {c.name: c for c in out}
    out += [Case("reimport", f"{fmt.lower()}-{base.family}-{base.variant}", base.seed, base.size, base.recipe, fmt)
            for base in (by_name[n] for n in REIMPORTED) for fmt in FORMATS]
    return out

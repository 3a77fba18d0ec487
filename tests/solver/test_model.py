import math
from pathlib import Path

import numpy as np
import pytest

from handshape_addon.solver import DEFAULT_RIG_FILE, DOF_INDEX, DOF_NAMES, ModelError, load_model

# Thesis Table 3-1 (% of hand length) and Table 3-2 (degrees), transcribed independently.
TABLE_3_1 = {"thumb": (17.1, None, 12.1), "index": (21.8, 14.1, 8.6), "middle": (24.5, 15.8, 9.8),
             "ring": (22.2, 15.3, 9.7), "little": (17.2, 10.8, 8.6)}
TABLE_3_2 = {"little": ((-30, 90), (0, 110), (0, 90), (-10, 40)), "ring": ((-30, 90), (0, 110), (0, 90), (-10, 20)),
             "middle": ((-30, 90), (0, 110), (0, 90), (-15, 15)), "index": ((-30, 90), (0, 110), (0, 90), (-20, 10))}


def test_table_3_1_lengths():
    model = load_model(hand_length=0.19)
    for f, (p, m, d) in TABLE_3_1.items():
        if f == "thumb":
            got = model.thumb.lengths[1:]
            want = (p, d)
        else:
            got, want = model.fingers[f].lengths, (p, m, d)
        np.testing.assert_allclose(np.array(got) / 0.19 * 100, want, rtol=1e-3)
    assert model.thumb.lengths[0] / 0.19 == pytest.approx(0.251)


def test_table_3_2_limits_and_couplings():
    model = load_model()
    for f, (mcp, pip, dip, abd) in TABLE_3_2.items():
        for dof, lim in (("mcp", mcp), ("pip", pip), ("dip", dip), ("abd", abd)):
            np.testing.assert_allclose(np.degrees(model.limits[DOF_INDEX[f"{f}_{dof}"]]), lim)
    for dof, lim in (("tm", (-10, 30)), ("mcp", (0, 60)), ("ip", (0, 90)), ("tr", (-10, 100)), ("tw", (-15, 15))):
        np.testing.assert_allclose(np.degrees(model.limits[DOF_INDEX[f"thumb_{dof}"]]), lim)
    assert model.dip_per_pip == pytest.approx(2 / 3)
    got = [(a, b, round(math.degrees(lo), 9), round(math.degrees(hi), 9)) for a, b, lo, hi in model.mcp_difference]
    assert got == [("index", "middle", -54, 25), ("middle", "ring", -45, 20), ("ring", "little", -44, 48)]


def test_mcp_inequalities_and_dip_coupling():
    model = load_model()
    q = np.zeros((2, len(DOF_NAMES)))
    q[1, DOF_INDEX["index_mcp"]] = math.radians(30)  # index 30 above middle: beyond +25
    assert model.mcp_inequalities_hold(q).tolist() == [True, False]
    q[:, DOF_INDEX["ring_pip"]] = math.radians(90)
    np.testing.assert_allclose(np.degrees(model.couple_dip(q)[:, DOF_INDEX["ring_dip"]]), 60.0)


def test_radii_scale_with_hand_length():
    small, large = load_model(hand_length=0.15), load_model(hand_length=0.19)
    assert large.fingers["index"].radii[1] == pytest.approx(9.5e-3)
    assert small.fingers["little"].radii[3] == pytest.approx(6.5e-3 * 0.15 / 0.19)
    assert large.palm_half_thickness == pytest.approx(14e-3)


def test_every_number_has_a_source_comment():
    for line in DEFAULT_RIG_FILE.read_text().splitlines():
        code = line.split("#")[0]
        if "=" in code and any(ch.isdigit() for ch in code.split("=", 1)[1]):
            assert "#" in line, f"no source comment: {line}"


def write(tmp_path, text):
    p = tmp_path / "hand.toml"
    p.write_text(text)
    return p


def corrupt(tmp_path, old, new):
    text = DEFAULT_RIG_FILE.read_text()
    assert old in text
    return write(tmp_path, text.replace(old, new, 1))


@pytest.mark.parametrize("old, new, key, words", [
    ("proximal = 0.218", "proximal = -0.218", "fingers.index.proximal", "positive"),
    ("proximal = 0.218", "proximal = 'long'", "fingers.index.proximal", "expected a number"),
    ("proximal = 0.218", "", "fingers.index.proximal", "missing"),
    ("index_pip = [0.0, 110.0]", "index_pip = [110.0, 0.0]", "limits.index_pip", "minimum is greater"),
    ("cmc = [0.22, 0.01, 0.087]", "cmc = [0.22, 0.01]", "thumb.cmc", "list of 3"),
    ("radius_mm = [12.0, 10.5, 9.5]", "radius_mm = [12.0, nan, 9.5]", "thumb.radius_mm[1]", "finite"),
    ("dip_per_pip = 0.6666666666666666", "dip_per_pip = true", "coupling.dip_per_pip", "expected a number"),
    ('fingers = ["index", "middle"]', 'fingers = ["index", "thumb"]', "coupling.mcp_difference[0].fingers", "two different"),
])
def test_bad_values_name_file_key_and_value(tmp_path, old, new, key, words):
    path = corrupt(tmp_path, old, new)
    with pytest.raises(ModelError) as err:
        load_model(path)
    msg = str(err.value)
    assert str(path) in msg and f"'{key}'" in msg and words in msg
    assert err.value.key == key


def test_missing_truncated_and_hostile_files(tmp_path):
    with pytest.raises(ModelError, match="not found") as err:
        load_model(tmp_path / "nope.toml")
    assert "nope.toml" in str(err.value)
    text = DEFAULT_RIG_FILE.read_text()
    with pytest.raises(ModelError, match="not valid TOML"):
        load_model(write(tmp_path, text[: len(text) // 2] + "\n[limits\n"))
    # Nothing in the file is ever evaluated: an expression is just a bad value.
    with pytest.raises(ModelError, match="expected a number"):
        load_model(corrupt(tmp_path, "distal = 0.121", "distal = \"__import__('os').system('false')\""))
    with pytest.raises(ModelError, match="missing"):
        load_model(write(tmp_path, "[hand]\nreference_length = 0.19\n"))


def test_bad_hand_length_and_side():
    with pytest.raises(ValueError, match="0.05-0.40 m"):
        load_model(hand_length=0.5)
    with pytest.raises(ValueError, match="0.05-0.40 m"):
        load_model(hand_length=float("nan"))
    with pytest.raises(ValueError, match="RIGHT, LEFT"):
        load_model(side="MIDDLE")


def test_solver_imports_without_blender():
    import subprocess
    import sys
    code = ("import sys; sys.modules['bpy'] = None; sys.modules['mathutils'] = None; "
            "import handshape_addon.solver as s; s.forward_kinematics(s.load_model(), s.load_model().zero_pose())")
    out = subprocess.run([sys.executable, "-c", code], cwd=Path(__file__).resolve().parents[2],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


def load_error(path):
    """The ModelError loading `path` raises; it must name the file and stay short."""
    with pytest.raises(ModelError) as err:
        load_model(path)
    msg = str(err.value)
    assert str(path) in msg and len(msg) < 400, msg
    return err.value


HUGE_ARRAY = "[" + ", ".join(["0.1"] * 10000) + "]"
COUPLING = DEFAULT_RIG_FILE.read_text().split("[[coupling.mcp_difference]]")
THIRD_PAIR = COUPLING[3]

# (old text, new text, key, words): one hostile edit of rigs/human_hand.toml each.
HOSTILE_EDITS = {
    # wrong types
    "string for a number": ("proximal = 0.218", 'proximal = "0.218"', "fingers.index.proximal",
                            "expected a number, got str"),
    "number for a list": ("mcp = [0.447, 0.0, 0.113]", "mcp = 0.447", "fingers.index.mcp",
                          "expected a list of 3 numbers, got float"),
    "string in a list": ("mcp = [0.447, 0.0, 0.113]", 'mcp = [0.447, "0", 0.113]', "fingers.index.mcp[1]",
                         "expected a number, got str"),
    "boolean in a list": ("cmc = [0.22, 0.01, 0.087]", "cmc = [0.22, true, 0.087]", "thumb.cmc[1]",
                          "expected a number, got bool"),
    "date for a number": ("distal = 0.121", "distal = 1979-05-27", "thumb.distal", "expected a number, got date"),
    "table for a number": ("proximal = 0.218", "proximal = { value = 0.218 }", "fingers.index.proximal",
                           "expected a number, got dict"),
    "list for a number": ("dip_per_pip = 0.6666666666666666", "dip_per_pip = [0.67]", "coupling.dip_per_pip",
                          "expected a number, got list"),
    "string for limits": ("index_abd = [-20.0, 10.0]", 'index_abd = "-20..10"', "limits.index_abd",
                          "expected a list of 2 numbers, got str"),
    "three limits": ("index_dip = [0.0, 90.0]", "index_dip = [0.0, 90.0, 5.0]", "limits.index_dip",
                     "expected a list of 2 numbers, got a list of 3"),
    "number for a table": ("[hand]", "hand = 3\n[old_hand]", "hand", "expected a table"),
    "number for a table of tables": ("[fingers.ring]", "[fingers]\nring = 4\n[ring]", "fingers.ring",
                                     "expected a table"),
    "number for an array of tables": ("[[coupling.mcp_difference]]" + "[[coupling.mcp_difference]]".join(COUPLING[1:]),
                                      "mcp_difference = 5\n", "coupling.mcp_difference",
                                      "expected an array of tables"),
    # missing keys
    "missing limit": ("thumb_ip = [0.0, 90.0]      # [T3-2]", "", "limits.thumb_ip", "missing"),
    "missing range": ("range = [-54.0, 25.0]", "", "coupling.mcp_difference[0].range", "missing"),
    "missing pair fingers": ('fingers = ["index", "middle"]', "", "coupling.mcp_difference[0].fingers", "missing"),
    "missing pair": ("[[coupling.mcp_difference]]" + THIRD_PAIR, "", "coupling.mcp_difference",
                     "missing the pairs [ring, little]"),
    # negative and zero lengths, radii and scales
    "negative length": ("distal = 0.121", "distal = -0.121", "thumb.distal", "positive"),
    "zero length": ("middle = 0.141", "middle = 0", "fingers.index.middle", "positive"),
    "negative radius": ("radius_mm = [9.5, 8.5, 7.5]", "radius_mm = [9.5, -8.5, 7.5]",
                        "fingers.index.radius_mm[1]", "positive"),
    "zero radius": ("radius_mm = [8.0, 7.2, 6.5]", "radius_mm = [8.0, 7.2, 0.0]", "fingers.little.radius_mm[2]",
                    "positive"),
    "negative palm": ("palm_half_thickness_mm = 14.0", "palm_half_thickness_mm = -14.0",
                      "hand.palm_half_thickness_mm", "positive"),
    "zero reference length": ("reference_length = 0.19", "reference_length = 0", "hand.reference_length",
                              "positive"),
    "negative offset": ("tr_offset = 0.0", "tr_offset = -0.1", "thumb.tr_offset", ">= 0"),
    "zero-length metacarpal": ("mcp = [0.447, 0.0, 0.113]", "mcp = [0.080, 0.0, 0.060]", "fingers.index.mcp",
                               "away from metacarpal_base"),
    # NaN and infinity
    "nan length": ("proximal = 0.218", "proximal = nan", "fingers.index.proximal", "finite"),
    "inf position": ("cmc = [0.22, 0.01, 0.087]", "cmc = [inf, 0.01, 0.087]", "thumb.cmc[0]", "finite"),
    "-inf hand length": ("default_length = 0.19", "default_length = -inf", "hand.default_length", "finite"),
    "nan limit": ("index_abd = [-20.0, 10.0]", "index_abd = [nan, 10.0]", "limits.index_abd[0]", "finite"),
    "nan rotation": ("base_rotation_deg = [-7.0, 6.0, 5.0]", "base_rotation_deg = [-7.0, -nan, 5.0]",
                     "thumb.base_rotation_deg[1]", "finite"),
    # limits
    "limits reversed": ("thumb_tw = [-15.0, 15.0]", "thumb_tw = [15.0, -15.0]", "limits.thumb_tw",
                        "minimum is greater"),
    "limits beyond a turn": ("thumb_tr = [-10.0, 100.0]", "thumb_tr = [-10.0, 1000.0]", "limits.thumb_tr",
                             "-180..180"),
    "hyperextending pip": ("ring_pip = [0.0, 110.0]", "ring_pip = [-10.0, 110.0]", "limits.ring_pip",
                           "minimum must be >= 0"),
    # magnitudes no hand has
    "huge length": ("proximal = 0.218", "proximal = 1e300", "fingers.index.proximal", "at most 1"),
    "huge integer": ("proximal = 0.218", "proximal = 9223372036854775807", "fingers.index.proximal", "at most 1"),
    "huge radius": ("radius_mm = [12.0, 10.5, 9.5]", "radius_mm = [12.0, 1e6, 9.5]", "thumb.radius_mm[1]",
                    "at most 50"),
    "huge rotation": ("base_rotation_deg = [-7.0, 6.0, 5.0]", "base_rotation_deg = [-7.0, 6.0, 1e9]",
                      "thumb.base_rotation_deg[2]", "at most 180"),
    "hand length out of range": ("default_length = 0.19", "default_length = 5.0", "hand.default_length",
                                 "hand length of 0.05-0.40 m"),
    "reference length out of range": ("reference_length = 0.19", "reference_length = 1e-9", "hand.reference_length",
                                      "hand length of 0.05-0.40 m"),
    "huge array": ("cmc = [0.22, 0.01, 0.087]", f"cmc = {HUGE_ARRAY}", "thumb.cmc",
                   "expected a list of 3 numbers, got a list of 10000"),
    "huge string": ("proximal = 0.218", f"proximal = '{'9' * 100000}'", "fingers.index.proximal",
                    "expected a number, got str"),
    # unknown keys
    "misspelt key": ("proximal = 0.218", "proximal = 0.218\nproximall = 0.218", "fingers.index.proximall",
                     "unknown key"),
    "unknown limit": ("index_abd = [-20.0, 10.0]", "index_abd = [-20.0, 10.0]\nindex_xyz = [0, 1]",
                      "limits.index_xyz", "unknown key: [limits] has only index_abd"),
    "unknown table": ("[hand]", "[evil]\ncode = \"__import__('os').system('false')\"\n[hand]", "evil",
                      "unknown key: the top level has only coupling, fingers, hand, limits, thumb"),
    "unknown finger": ("[fingers.index]", "[fingers.sixth]\nproximal = 0.2\n[fingers.index]", "fingers.sixth",
                       "unknown key"),
    "unknown pair field": ("range = [-54.0, 25.0]", "range = [-54.0, 25.0]\nweight = 1",
                           "coupling.mcp_difference[0].weight", "unknown key"),
    "quoted key with a dot": ("[hand]", '"fingers.index" = 1\n[hand]', "fingers.index", "unknown key"),
    # couplings
    "dip ratio": ("dip_per_pip = 0.6666666666666666", "dip_per_pip = 3", "coupling.dip_per_pip",
                  "between 0 and 1.5"),
    "code for a finger": ('fingers = ["index", "middle"]', "fingers = [\"__import__('os')\", \"middle\"]",
                          "coupling.mcp_difference[0].fingers", "two different fingers"),
    "number for a finger": ('fingers = ["index", "middle"]', 'fingers = [1, "middle"]',
                            "coupling.mcp_difference[0].fingers", "two different fingers"),
    "pair reversed": ('fingers = ["index", "middle"]', 'fingers = ["middle", "index"]',
                      "coupling.mcp_difference[0].fingers", "each pair of neighbours once"),
    "pair not neighbours": ('fingers = ["middle", "ring"]', 'fingers = ["index", "ring"]',
                            "coupling.mcp_difference[1].fingers", "each pair of neighbours once"),
    "pair twice": ('fingers = ["middle", "ring"]', 'fingers = ["index", "middle"]',
                   "coupling.mcp_difference[1].fingers", "each pair of neighbours once"),
    "range reversed": ("range = [-54.0, 25.0]", "range = [25.0, -54.0]", "coupling.mcp_difference[0].range",
                       "lower bound must be below"),
    "range without equal flexion": ("range = [-54.0, 25.0]", "range = [5.0, 25.0]",
                                    "coupling.mcp_difference[0].range", "lower < 0 < upper"),
    "code for a number": ("distal = 0.121", "distal = \"__import__('os').system('false')\"", "thumb.distal",
                          "expected a number, got str"),
}


@pytest.mark.parametrize("old, new, key, words", HOSTILE_EDITS.values(), ids=HOSTILE_EDITS.keys())
def test_hostile_edits_name_file_key_and_value(tmp_path, old, new, key, words):
    error = load_error(corrupt(tmp_path, old, new))
    assert error.key == key and f"'{key}'" in str(error) and words in str(error), str(error)
    if words != "missing" and not words.startswith("missing the"):
        assert " = " in str(error), "the value at fault is shown"


@pytest.mark.parametrize("content, words", [
    (b"", "'hand.reference_length': missing"),
    (b"\xff\xfe\x00h\x00a\x00n\x00d", "cannot read the hand model file"),
    (b"[hand]\nreference_length = 0.19\x00\n", "not valid TOML"),
    (b"distal = __import__('os').system('false')\n", "not valid TOML"),
    (b"cmc = " + b"[" * 5000 + b"]" * 5000 + b"\n", "nested too deeply"),
    (b"# padding\n" * 110_000, "a hand model is a few kB"),
], ids=["empty", "utf-16", "nul byte", "bare code", "deep nesting", "too large"])
def test_unreadable_files_name_the_file(tmp_path, content, words):
    path = tmp_path / "hand.toml"
    path.write_bytes(content)
    assert words in str(load_error(path))


def test_a_directory_is_not_a_hand_model(tmp_path):
    assert "cannot read" in str(load_error(tmp_path))


def test_every_truncation_is_a_model_error_or_the_same_model(tmp_path):
    text = DEFAULT_RIG_FILE.read_text()
    whole = load_model()
    for cut in range(0, len(text), 53):
        path = write(tmp_path, text[:cut])
        try:
            model = load_model(path)
        except ModelError as err:
            assert str(path) in str(err)
            continue
        # Only a comment or blank lines were cut off.
        assert text[cut:].lstrip().startswith("#") or not text[cut:].strip()
        np.testing.assert_array_equal(model.limits, whole.limits)


def test_nothing_in_the_file_is_evaluated(tmp_path, monkeypatch):
    import builtins
    sentinel = tmp_path / "evaluated"
    code = f"__import__('os').system('touch {sentinel}')"

    def refuse(*args, **kwargs):
        raise AssertionError("the loader evaluated something")

    for name in ("eval", "exec", "compile"):
        monkeypatch.setattr(builtins, name, refuse)
    for old, new in (("distal = 0.121", f'distal = "{code}"'), ("[hand]", f'[hand]\n"{code}" = 1'),
                     ('fingers = ["index", "middle"]', f'fingers = ["{code}", "middle"]')):
        load_error(corrupt(tmp_path, old, new))
    assert not sentinel.exists()


def test_a_model_is_read_once_and_again_when_its_file_changes(tmp_path):
    path = write(tmp_path, DEFAULT_RIG_FILE.read_text())
    first = load_model(path, hand_length=0.19)
    assert load_model(path, hand_length=0.19) is first
    assert load_model(path, hand_length=0.2) is not first
    with pytest.raises(ValueError):
        first.limits[0, 0] = 0.0  # shared by every caller: nobody may change it in place
    index_mcp = DOF_INDEX["index_mcp"]
    text = path.read_text()
    assert "index_mcp = [-30.0, 90.0]" in text
    path.write_text(text.replace("index_mcp = [-30.0, 90.0]", "index_mcp = [-30.0, 80.0]", 1))  # same size
    edited = load_model(path, hand_length=0.19)
    assert math.degrees(edited.limits[index_mcp, 1]) == pytest.approx(80)
    assert math.degrees(first.limits[index_mcp, 1]) == pytest.approx(90)

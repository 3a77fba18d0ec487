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

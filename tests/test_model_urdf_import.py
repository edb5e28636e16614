"""The URDF importer: a hand-made biped with a known lumped result; COMAN's shipped URDF against
the hand-lumped coman.toml (every difference bounded); tau_g and M of the imported chains against
Pinocchio on the original 3D URDF (non-sagittal joints locked, the support foot fixed) to 1e-9;
hostile and malformed URDFs refused with one line; ``hybridwalk import-urdf`` end to end."""

from __future__ import annotations

import math
import re
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from hybridwalk.cli import main
from hybridwalk.derivation.symbolic import derive
from hybridwalk.errors import ModelError, OptionError
from hybridwalk.model import load_model
from hybridwalk.model import urdf_tree
from hybridwalk.model.drive_table import load_drive_table
from hybridwalk.model.urdf_import import ImportOptions, import_urdf, lump, parse_assignments
from hybridwalk.model.urdf_tree import parse_urdf, read_urdf

from test_model_chain import cli_refuses

DATA = Path(str(resources.files("hybridwalk").joinpath("data")))
COMAN_URDF = DATA / "urdf" / "coman.urdf"
COMAN_DRIVES = DATA / "drives" / "coman-sea.toml"
#: coman.toml's trunk, option B of PARAMETERS.md §6.3: the URDF's Waist + DWL + DWS scaled to 17.65 kg.
OPTION_B = ImportOptions(drop=("DWYTorso", "imu_link"), total_mass=17.65, name="coman")


def _inertial(mass, com, iyy, rpy="0 0 0"):
    return (f'<inertial><origin xyz="{com}" rpy="{rpy}"/><mass value="{mass}"/>'
            f'<inertia ixx="0.001" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="0.002"/></inertial>')


def _joint(name, kind, parent, child, xyz, axis="0 1 0", limit='<limit lower="-1" upper="1.5" effort="50" velocity="4"/>'):
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}"/><axis xyz="{axis}"/>{limit}</joint>')


def toy_biped() -> str:
    """Pelvis; per leg: hip pitch (y = +-0.1), thigh 0.3 m, knee, shank with a fixed cover, ankle
    pitch, ankle roll, foot. The expected lumped values are written out in the tests."""
    parts = ['<robot name="toy">', f'<link name="pelvis">{_inertial(4.0, "0.01 0 0.1", 0.03)}</link>']
    for s, y in (("l", 0.1), ("r", -0.1)):
        parts += [f'<link name="{s}_thigh">{_inertial(2.0, f"0.02 {y / 10} -0.15", 0.01)}</link>',
                  f'<link name="{s}_shank">{_inertial(1.5, "0 0 -0.1", 0.005)}</link>',
                  f'<link name="{s}_cover">{_inertial(0.5, "0.04 0 -0.2", 0.001)}</link>',
                  f'<link name="{s}_ankle_link"/>',
                  f'<link name="{s}_foot">{_inertial(0.5, "0.03 0 -0.04", 0.002)}</link>',
                  _joint(f"{s}_hip_pitch", "revolute", "pelvis", f"{s}_thigh", f"0 {y} 0"),
                  _joint(f"{s}_knee", "revolute", f"{s}_thigh", f"{s}_shank", "0 0 -0.3"),
                  _joint(f"{s}_cover_fix", "fixed", f"{s}_shank", f"{s}_cover", "0 0 0"),
                  _joint(f"{s}_ankle_pitch", "revolute", f"{s}_shank", f"{s}_ankle_link", "0 0 -0.3"),
                  _joint(f"{s}_ankle_roll", "revolute", f"{s}_ankle_link", f"{s}_foot", "0 0 0", axis="1 0 0")]
    return "\n".join(parts + ["</robot>"])


@pytest.fixture(scope="module")
def drives():
    return load_drive_table(COMAN_DRIVES)


def test_two_bodies_lumped_by_the_parallel_axis_theorem():
    """Two links on a fixed joint, the second's inertia turned by rpy (its local z is world y)."""
    xml = ('<robot name="two"><link name="a">' + _inertial(1.0, "0.1 0.5 0", 0.02) + '</link>'
           '<link name="b">' + _inertial(3.0, "0 0 0", 0.04, rpy="1.5707963267948966 0 0") + '</link>'
           + _joint("fix", "fixed", "a", "b", "0 0 0.2") + "</robot>")
    tree = parse_urdf(xml.encode(), "two.urdf")
    seg = lump(tree, tree.poses({}), ["a", "b"])
    assert seg.mass == 4.0 and seg.bodies == ("a", "b")
    np.testing.assert_allclose(seg.com, [0.025, 0.15], atol=1e-15)
    # I_yy: a's 0.02, b's local izz 0.002 (rpy turns local z onto world y), plus m d^2 in x-z only
    expected = 0.02 + 0.002 + 1.0 * (0.075 ** 2 + 0.15 ** 2) + 3.0 * (0.025 ** 2 + 0.05 ** 2)
    assert seg.inertia == pytest.approx(expected, abs=1e-15)


def test_toy_biped_has_the_hand_lumped_chain(drives):
    imp = import_urdf(parse_urdf(toy_biped().encode(), "toy.urdf"), drives)
    assert imp.joints == {"l_hip": "l_hip_pitch", "l_knee": "l_knee", "l_ankle": "l_ankle_pitch",
                          "r_hip": "r_hip_pitch", "r_knee": "r_knee", "r_ankle": "r_ankle_pitch"}
    rss = {link.name: link for link in imp.model.mode("rss").links}
    shank_I = 0.005 + 0.001 + 1.5 * (0.01 ** 2 + 0.025 ** 2) + 0.5 * (0.03 ** 2 + 0.075 ** 2)
    thigh = rss["support_thigh"]
    assert (thigh.length, thigh.axis, thigh.mass) == (0.3, 0.0, 2.0)
    assert (thigh.com_along, thigh.com_across, thigh.inertia) == pytest.approx((0.15, 0.02, 0.01), abs=1e-15)
    shank = rss["support_shank"]
    assert (shank.mass, shank.com_along, shank.com_across) == pytest.approx((2.0, 0.175, 0.01), abs=1e-15)
    assert shank.inertia == pytest.approx(shank_I, abs=1e-15)
    trunk = rss["trunk"]
    assert (trunk.length, trunk.mass, trunk.com_along, trunk.com_across) == pytest.approx((0, 4, 0.1, 0.01), abs=1e-15)
    swing = rss["swing_thigh"]  # hanging: along is down, across is backward
    assert (swing.axis, swing.com_along, swing.com_across) == pytest.approx((math.pi, 0.15, -0.02), abs=1e-15)
    foot = rss["swing_foot"]
    assert (foot.length, foot.axis, foot.com_along, foot.com_across) == pytest.approx((0, math.pi, 0.04, -0.03))
    assert imp.model.mode("lss").mirror_of == "rss"
    ds = {link.name: link for link in imp.model.mode("ds").links}
    assert (ds["shanks"].mass, ds["shanks"].inertia, ds["shanks"].N) == pytest.approx((4.0, 2 * shank_I, 0.396))
    assert ds["shanks"].com_along == pytest.approx(0.175, abs=1e-15)
    assert imp.model.mode("ds").n_drives == 6
    # support side negated (URDF [-1, 1.5] -> [-1.5, 1]), swing side as in the URDF
    assert rss["support_shank"].limits == (-1.5, 1.0) and rss["swing_thigh"].limits == (-1.0, 1.5)
    assert "toy.urdf" in imp.text and "l_shank + l_cover" in imp.text


#: coman.toml as it was lumped by hand from the same URDF before it was generated (PARAMETERS.md
#: section 6, 6 significant digits): (link, mass, com_along, com_across, inertia) per RSS and DS link.
HAND_LUMPED = {
    "rss": [("support_shank", 2.13974, 0.075856, 0.001922, 0.0107086),
            ("support_thigh", 3.61731, 0.125336, 0.00074, 0.0265146),
            ("trunk", 4.80298, 0.086072, -0.007267, 0.021883),
            ("swing_thigh", 3.61731, 0.100464, -0.00074, 0.0265146),
            ("swing_shank", 2.13974, 0.125144, -0.001922, 0.0107086),
            ("swing_foot", 0.666467, 0.043062, -0.009692, 0.0015852)],
    "ds": [("shanks", 4.27948, 0.075856, 0.001922, 0.0214173),
           ("thighs", 7.23461, 0.125336, 0.00074, 0.0530292),
           ("trunk", 4.80298, 0.086072, -0.007267, 0.021883)],
}


def test_the_shipped_coman_model_is_the_import_of_its_urdf(drives):
    """hybridwalk/data/models/coman.toml is, below its header comment, exactly what import-urdf
    writes for COMAN's URDF with option B's choices (torso shell and IMU dropped, trunk scaled to
    17.65 kg): regenerating it gives the same file."""
    shipped = (DATA / "models" / "coman.toml").read_text(encoding="utf-8")
    generated = import_urdf(read_urdf(COMAN_URDF), drives, OPTION_B).text
    assert shipped.endswith(generated)
    assert all(not line or line.startswith("#") for line in shipped[:-len(generated)].splitlines())


#: The example-robot-data 6.0.0 bipeds shipped with hybridwalk: model name -> URDF file.
ROBOTS = {"g1": "g1_29dof_rev_1_0.urdf", "romeo": "romeo_small.urdf"}


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_the_shipped_robot_models_are_the_import_of_their_urdfs(name):
    """hybridwalk/data/models/<robot>.toml is, below its header comment, exactly what import-urdf
    writes for the shipped URDF with the robot's drive table (the command in the header)."""
    shipped = (DATA / "models" / f"{name}.toml").read_text(encoding="utf-8")
    table = load_drive_table(DATA / "drives" / f"{name}-sea.toml")
    generated = import_urdf(read_urdf(DATA / "urdf" / ROBOTS[name]), table, ImportOptions(name=name)).text
    assert shipped.endswith(generated)
    header = shipped[:-len(generated)]
    assert all(not line or line.startswith("#") for line in header.splitlines())
    assert f"hybridwalk/data/urdf/{ROBOTS[name]} --drives hybridwalk/data/drives/{name}-sea.toml" in header


def test_coman_import_against_the_hand_lumped_model(drives):
    """The generated COMAN model against the hand-lumped one it replaced: masses, COMs and
    inertias equal to the 6 significant digits the hand-lumped file was written with (the bounds
    its header states); the LSS mirror and the physical maps as before."""
    got = import_urdf(read_urdf(COMAN_URDF), drives, OPTION_B).model
    assert got.physical_joints == ("l_ankle", "l_knee", "l_hip", "r_ankle", "r_knee", "r_hip")
    assert got.mode_names == ("rss", "lss", "ds") and got.mode("lss").mirror_of == "rss"
    for mode, rows in HAND_LUMPED.items():
        links = got.mode(mode).links
        assert [link.name for link in links] == [r[0] for r in rows]
        for link, (_, mass, along, across, inertia) in zip(links, rows):
            assert link.mass == pytest.approx(mass, rel=2e-6)
            assert link.inertia == pytest.approx(inertia, rel=1e-5)
            assert (link.com_along, link.com_across) == pytest.approx((along, across), abs=5e-7)
    assert sum(link.mass for link in got.mode("rss").links) + got.mode("rss").links[-1].mass == pytest.approx(17.65)
    # the whole URDF (torso, arms, IMU: no option) is a different, heavier trunk
    full = import_urdf(read_urdf(COMAN_URDF), drives).model.mode("rss").links[2]
    assert full.mass == pytest.approx(19.2068, abs=1e-4)


def _pinocchio_fixed_foot(urdf: str, imp, mode: str, posture: dict[str, float]):
    """(q -> (tau_g, M)) from Pinocchio on the 3D URDF: floating base, every joint but the six pitch
    joints locked at ``posture``, the support foot's pose held at its import-posture pose. With
    x(q) the full configuration and T = dx/dq = [-J_b^-1 J_q dq_j/dq; dq_j/dq] (foot Jacobian J),
    M_chain = T^T M T and tau_g = -T^T g(x) (Pinocchio's g = dU/dx)."""
    pin = pytest.importorskip("pinocchio", reason="Pinocchio (PyPI 'pin', in the test extra) is needed")
    full = pin.buildModelFromXML(urdf, pin.JointModelFreeFlyer())
    q_ref = pin.neutral(full)
    for name, angle in posture.items():
        q_ref[full.joints[full.getJointId(name)].idx_q] = angle
    keep = set(imp.joints.values())
    lock = [full.getJointId(n) for n in list(full.names)[2:] if n not in keep]
    pm = pin.buildReducedModel(full, lock, q_ref)
    pm.gravity.linear = np.array([0.0, 0.0, -imp.model.gravity])
    data = pm.createData()
    model = imp.model
    support = "l_ankle" if mode == "lss" else "r_ankle"
    fid = pm.getFrameId(read_urdf_tree(urdf).joint(imp.joints[support]).child)
    P = np.zeros((6, 6))
    for i, role in enumerate(model.physical_joints):
        P[pm.joints[pm.getJointId(imp.joints[role])].idx_v - 6, i] = 1.0
    PE = P @ model.embedding(mode)
    pin.framesForwardKinematics(pm, data, pin.neutral(pm))
    foot0 = data.oMf[fid].copy()

    def at(qc):
        x = pin.neutral(pm)
        x[7:] = PE @ qc
        pin.framesForwardKinematics(pm, data, x)
        x[:7] = pin.SE3ToXYZQUAT(foot0 * data.oMf[fid].inverse())
        g = pin.computeGeneralizedGravity(pm, data, x)
        M = pin.crba(pm, data, x)
        M = np.triu(M) + np.triu(M, 1).T
        J = pin.computeFrameJacobian(pm, data, x, fid, pin.ReferenceFrame.LOCAL)
        T = np.vstack([-np.linalg.solve(J[:, :6], J[:, 6:] @ PE), PE])
        return -T.T @ g, T.T @ M @ T
    return at


def read_urdf_tree(text: str):
    return parse_urdf(text.encode(), "check.urdf")


COMAN_POSTURE = {"WaistLat": 0.2, "WaistYaw": 0.3, "RShSag": 0.4, "LHipLat": 0.0}


def flipped_toy() -> str:
    """The toy with its left knee and right ankle turning about -y (the physical signs flip)."""
    text = toy_biped()
    for joint in ("l_knee", "r_ankle_pitch"):
        head = f'<joint name="{joint}" type="revolute">'
        start = text.index(head)
        end = text.index("</joint>", start)
        text = text[:start] + text[start:end].replace('axis xyz="0 1 0"', 'axis xyz="0 -1 0"') + text[end:]
    return text


#: Locked joints away from 0 on G1 and Romeo (waist or trunk, head, an arm; the hips' yaw and roll
#: stay at 0, where the pitch axes are parallel).
G1_POSTURE = {"waist_yaw_joint": 0.2, "waist_roll_joint": 0.1, "waist_pitch_joint": -0.15,
              "left_shoulder_pitch_joint": 0.3, "right_elbow_joint": 0.4}
ROMEO_POSTURE = {"TrunkYaw": 0.2, "NeckYaw": -0.2, "LShoulderPitch": 0.3}


@pytest.mark.parametrize("robot, posture", [("toy", {"l_ankle_roll": 0.3, "r_ankle_roll": -0.2}), ("flipped", {}),
                                            ("coman", {}), ("coman", COMAN_POSTURE), ("g1", G1_POSTURE),
                                            ("romeo", ROMEO_POSTURE)])
@pytest.mark.parametrize("mode", ["rss", "lss", "ds"])
def test_imported_chain_equals_pinocchio_on_the_3d_urdf(drives, robot, posture, mode):
    """tau_g and M of the imported chain (hybridwalk's sympy derivation) equal Pinocchio's on the
    original 3D URDF at 10 random postures, to 1e-9 (LSS as its own chain, mirror_tolerance=0:
    COMAN's left and right legs differ by 2.6e-9 in their last digits; the mirror's error is 1e-7)."""
    urdf = {"toy": toy_biped, "flipped": flipped_toy}.get(robot, (DATA / "urdf" / ROBOTS.get(robot, "coman.urdf")).read_text)()
    imp = import_urdf(read_urdf_tree(urdf), drives, ImportOptions(posture=posture, mirror_tolerance=0.0))
    if robot == "flipped":
        assert imp.axis_signs == {"l_ankle": 1, "l_knee": -1, "l_hip": 1, "r_ankle": -1, "r_knee": 1, "r_hip": 1}
        assert imp.model.mode("rss").link_physical[0] == (("r_ankle", 1),)  # support side: -(-1)
    pinocchio_at = _pinocchio_fixed_foot(urdf, imp, mode, posture)
    d = derive(imp.model, mode)
    tau = sp.lambdify([d.q], d.tau_g, "numpy")
    M = sp.lambdify([d.q], d.mass_matrix, "numpy")
    tol = 1e-9
    rng = np.random.default_rng(15)
    for _ in range(10):
        q = rng.uniform(-1.0, 1.0, d.n)
        tau_pin, M_pin = pinocchio_at(q)
        np.testing.assert_allclose(np.asarray(tau(q), float).ravel(), tau_pin, rtol=0, atol=tol)
        np.testing.assert_allclose(np.asarray(M(q), float), M_pin, rtol=0, atol=tol)


BAD = {
    "entities": ('<?xml version="1.0"?><!DOCTYPE r [<!ENTITY a "aaaaaaaa"><!ENTITY b "&a;&a;&a;&a;">]>'
                 '<robot name="r"><link name="&b;"/></robot>', "refused XML"),
    "external": ('<?xml version="1.0"?><!DOCTYPE r [<!ENTITY x SYSTEM "file:///etc/passwd">]>'
                 '<robot name="r"><link name="&x;"/></robot>', "refused XML"),
    "not xml": ("<robot><link", "not well-formed XML"),
    "root": ("<model/>", "root element must be <robot>"),
    "no name": ('<robot><link/></robot>', "a link has no name"),
    "nan mass": ('<robot><link name="a">' + _inertial("nan", "0 0 0", 0.1) + "</link></robot>", "must be finite"),
    "negative mass": ('<robot><link name="a">' + _inertial(-1, "0 0 0", 0.1) + "</link></robot>", "must be >= 0"),
    "inertia": ('<robot><link name="a">' + _inertial(1, "0 0 0", -0.1) + "</link></robot>", "positive semidefinite"),
    "com": ('<robot><link name="a">' + _inertial(1, "0 0", 0.1) + "</link></robot>", "must be 3 numbers"),
    "unknown parent": ('<robot><link name="a"/>' + _joint("j", "fixed", "zz", "a", "0 0 0") + "</robot>",
                       "unknown link 'zz'"),
    "cycle": ('<robot><link name="r"/><link name="a"/><link name="b"/>' + _joint("j1", "fixed", "a", "b", "0 0 0")
              + _joint("j2", "fixed", "b", "a", "0 0 0") + "</robot>", "cycle"),
    "two parents": ('<robot><link name="a"/><link name="b"/><link name="c"/>' + _joint("j1", "fixed", "a", "c", "0 0 0")
                    + _joint("j2", "fixed", "b", "c", "0 0 0") + "</robot>", "child of two joints"),
    "prismatic": ('<robot><link name="a"/><link name="b"/>' + _joint("j", "prismatic", "a", "b", "0 0 0")
                  + "</robot>", "only fixed, revolute, continuous"),
    "no limit": ('<robot><link name="a"/><link name="b"/>' + _joint("j", "revolute", "a", "b", "0 0 0", limit="")
                 + "</robot>", "limit is missing"),
    "missing attribute": ('<robot><link name="a"/><link name="b"/><joint name="j" type="fixed"><parent link="a"/>'
                          '</joint></robot>', "child link is missing"),
}


def test_a_point_mass_is_a_body():
    """A zero inertia tensor (a point mass, say a sensor frame) is positive semidefinite: read."""
    text = ('<robot><link name="a"><inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.1"/>'
            '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link></robot>')
    parse_urdf(text.encode(), "point.urdf")


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_urdfs_are_refused_with_one_line(case):
    text, fragment = BAD[case]
    with pytest.raises(ModelError) as err:
        parse_urdf(text.encode(), "bad.urdf")
    assert fragment in str(err.value) and "\n" not in str(err.value) and str(err.value).startswith("bad.urdf: ")


def test_size_and_link_limits(monkeypatch):
    monkeypatch.setattr(urdf_tree, "MAX_URDF_LINKS", 3)
    with pytest.raises(ModelError, match="more than the limit of 3"):
        parse_urdf(toy_biped().encode(), "toy.urdf")
    monkeypatch.setattr(urdf_tree, "MAX_URDF_BYTES", 100)
    with pytest.raises(ModelError, match="refused before parsing"):
        parse_urdf(toy_biped().encode(), "toy.urdf")


def test_import_refusals(drives):
    tree = parse_urdf(toy_biped().encode(), "toy.urdf")
    cases = [(ImportOptions(joints={"l_hip": "l_ankle_roll"}), "does not turn about +-y"),
             (ImportOptions(joints={"x_hip": "l_knee"}), "unknown joint role"),
             (ImportOptions(joints={"l_hip": "r_hip_pitch"}), "must be distinct"),
             (ImportOptions(joints={"l_hip": "l_knee", "l_knee": "l_hip_pitch"}), "is not above"),
             (ImportOptions(posture={"l_knee": 0.1}), "must be at 0"),
             (ImportOptions(posture={"nope": 0.1}), "no joint 'nope'"),
             (ImportOptions(drop=("l_shank",)), "removes the pitch joint"),
             (ImportOptions(total_mass=1.0), "leaves no trunk mass")]
    for options, fragment in cases:
        with pytest.raises(ModelError, match=re.escape(fragment)):
            import_urdf(tree, drives, options)
    assert parse_assignments("l_hip=A, r_hip=B", "--joints") == {"l_hip": "A", "r_hip": "B"}
    with pytest.raises(OptionError, match="--posture"):
        parse_assignments("a=x", "--posture", float)


def test_cli_import_urdf_writes_a_model_that_loads_and_derives(tmp_path, capsys):
    out = tmp_path / "coman_urdf.toml"
    argv = ["import-urdf", str(COMAN_URDF), "--drives", str(COMAN_DRIVES), "-o", str(out),
            "--drop", "DWYTorso,imu_link", "--total-mass", "17.65", "--name", "coman_urdf"]
    assert main(argv) == 0
    assert "17.65 kg" in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["coman_urdf.toml"]
    model = load_model(out)
    assert model.name == "coman_urdf" and model.mode_names == ("rss", "lss", "ds")
    assert derive(model, "rss").n == 6
    text = out.read_text()
    assert "URDF RLowLeg + RFootmot" in text and "ESTIMATE: URDF Waist + DWL + DWS" in text


@pytest.mark.parametrize("extra, fragment", [(["--posture", "WaistLat"], "--posture"),
                                             (["--joints", "l_hip=Nope"], "no joint 'Nope'"),
                                             (["--drives", "/nonexistent.toml"], "no such drive table")])
def test_cli_import_urdf_refuses_bad_input(tmp_path, capsys, extra, fragment):
    work = tmp_path / "out"
    argv = ["import-urdf", str(COMAN_URDF), "--drives", str(COMAN_DRIVES), "-o", str(work / "m.toml"), *extra]
    cli_refuses(argv, fragment, work, capsys)


def test_drive_table_overrides_and_names_joints(tmp_path):
    """A [joints.<role>] table overrides constants and limits and names the URDF joint; --joints
    (ImportOptions.joints) wins over it."""
    table = COMAN_DRIVES.read_text() + (
        '\n[joints.l_knee]\nurdf_joint = "l_hip_pitch"\nP = 300.0\nlimits = [-0.5, 1.0]\n'
        'basis = { P = "ESTIMATE: softer", limits = "a test range" }\n')
    path = tmp_path / "toy-drives.toml"
    path.write_text(table)
    drives = load_drive_table(path)
    assert drives.joints["l_knee"].values["P"] == 300.0 and drives.joints["r_knee"].values["P"] == 395.46
    tree = parse_urdf(toy_biped().encode(), "toy.urdf")
    with pytest.raises(ModelError, match="must be distinct"):  # the table names l_hip_pitch as l_knee
        import_urdf(tree, drives)
    imp = import_urdf(tree, drives, ImportOptions(joints={"l_knee": "l_knee"}))
    swing_shank = imp.model.mode("rss").links[4]
    assert swing_shank.limits == (-0.5, 1.0) and imp.model.mode("rss").drives[4].P == 300.0
    assert "ESTIMATE: softer" in imp.text and "a test range" in imp.text
    lss = imp.model.mode("lss")  # the left knee's own drive and range: no longer RSS's mirror
    assert lss.mirror_of is None and lss.links[1].limits == (-1.0, 0.5) and lss.drives[1].P == 300.0
    path.write_text(table.replace("P = 300.0", "P = -1.0"))
    with pytest.raises(ModelError, match=re.escape("joints.l_knee.P must be > 0")):
        load_drive_table(path)


def test_urdf_names_cannot_inject_toml(drives, tmp_path):
    """A link name with a character-referenced line break and a file name with a quote stay inside
    their comment and string: the model loads with the toy's numbers."""
    evil = toy_biped().replace('"l_cover"', '"l_cover&#10;mass = 100.0&#13;&#10;[modes.x]"')
    imp = import_urdf(parse_urdf(evil.encode(), 'to"y\\.urdf'), drives)
    assert imp.model.mode("rss").links[4].mass == 2.0 and "x" not in imp.model.mode_names
    assert 'to"y' in imp.model.description

"""The exported URDF: tau_g and M against an independent rigid-body library (Pinocchio); well-formed
XML whose names round-trip, whatever a model's text fields hold; duplicate link names refused."""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from hybridwalk.cli import main
from hybridwalk.errors import ModelError
from hybridwalk.model import load_model
from hybridwalk.model.urdf import BASE_LINK, mode_urdf, xml_comment

from conftest import COMAN_MODES, box_sample
from test_model_chain import cli_refuses

try:  # defusedxml when installed; else ElementTree, which is safe here: the input is our own output
    from defusedxml.ElementTree import fromstring as parse_xml
except ImportError:
    parse_xml = ET.fromstring

CHAIN2 = (Path(__file__).parents[1] / "hybridwalk" / "data" / "models" / "chain2.toml").read_text()
INJECTION = '--> <robot name="evil"/> <!-- ]]> &amp; <![CDATA[ x'


def _pinocchio_model(path, gravity):
    pin = pytest.importorskip("pinocchio", reason="Pinocchio (PyPI 'pin', in the test extra) is needed")
    model = pin.buildModelFromUrdf(str(path))
    model.gravity.linear = np.array([0.0, 0.0, -gravity])
    return model, model.createData()


@pytest.mark.slow
@pytest.mark.parametrize("mode", COMAN_MODES)
def test_exported_urdf_matches_pinocchio(coman, coman_functions, tmp_path, rng, mode):
    pin = pytest.importorskip("pinocchio", reason="Pinocchio (PyPI 'pin', in the test extra) is needed")
    path = tmp_path / f"{mode}.urdf"
    assert main(["export-urdf", "--mode", mode, "-o", str(path)]) == 0
    model, data = _pinocchio_model(path, coman.gravity)
    assert [model.names[i] for i in range(1, model.njoints)] == list(coman.mode(mode).joint_names)
    f = coman_functions[mode]
    for q in np.vstack([box_sample(coman.mode(mode), rng, 10), rng.uniform(-np.pi, np.pi, (5, model.nq))]):
        # Pinocchio's generalized gravity is dU_g/dq = -tau_g
        g = pin.computeGeneralizedGravity(model, data, q)
        np.testing.assert_allclose(np.asarray(f["tau_g"](q)).ravel(), -g, atol=1e-9, rtol=0)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(np.asarray(f["mass_matrix"](q)), M, atol=1e-9, rtol=0)
        dq = rng.uniform(-2, 2, model.nq)
        # C(q, dq) dq: Pinocchio's nonLinearEffects minus gravity
        Cdq = pin.nonLinearEffects(model, data, q, dq) - g
        np.testing.assert_allclose(np.asarray(f["coriolis"](q, dq)) @ dq, Cdq, atol=1e-9, rtol=0)


def test_urdf_export_is_deterministic(tmp_path):
    a, b = tmp_path / "a.urdf", tmp_path / "b.urdf"
    assert main(["export-urdf", "--mode", "ds", "-o", str(a)]) == 0
    assert main(["export-urdf", "--mode", "ds", "-o", str(b)]) == 0
    assert a.read_bytes() == b.read_bytes()


def _round_trip(text: str, model, mode: str) -> ET.Element:
    """Parse the URDF and check it names exactly the mode's links and joints, in q order."""
    robot = parse_xml(text)
    m = model.mode(mode)
    assert robot.tag == "robot" and robot.get("name") == f"{model.name}_{m.name}"
    assert [e.get("name") for e in robot.findall("link")] == [BASE_LINK] + [lk.name for lk in m.links]
    assert [e.get("name") for e in robot.findall("joint")] == list(m.joint_names)
    assert [e.find("child").get("link") for e in robot.findall("joint")] == [lk.name for lk in m.links]
    assert len(robot) == 1 + 2 * m.n_joints  # nothing else was injected
    return robot


@pytest.mark.parametrize("mode", COMAN_MODES)
def test_urdf_is_well_formed_and_round_trips_the_names(coman, mode):
    text = mode_urdf(coman, mode)
    _round_trip(text, coman, mode)
    assert text.count("<!--") == text.count("-->") == 1


def test_an_injection_in_the_description_stays_inert(tmp_path):
    hostile = tmp_path / "hostile.toml"
    hostile.write_text(CHAIN2.replace('(test model)."', '(test model) ' + INJECTION.replace('"', '\\"') + '"', 1))
    model = load_model(hostile)
    assert INJECTION in model.description
    out = tmp_path / "x.urdf"
    assert main(["export-urdf", "--model", str(hostile), "--mode", "ss", "-o", str(out)]) == 0
    robot = _round_trip(out.read_text(), model, "ss")
    assert robot.find(".//robot") is None and "evil" not in ET.tostring(robot, encoding="unicode")


def test_hand_built_hostile_names_are_escaped():
    """A Model built by hand (not loaded) is not validated; its names are still escaped."""
    base = load_model("chain2")
    ss = base.mode("ss")
    links = tuple(dataclasses.replace(lk, name=f"{lk.name}{INJECTION}", joint=f'{lk.joint}"/><x a="') for lk in ss.links)
    hostile_mode = dataclasses.replace(ss, name="ss" + INJECTION, links=links)
    model = dataclasses.replace(base, name="m" + INJECTION, modes=(hostile_mode,))
    text = mode_urdf(model, hostile_mode.name)
    _round_trip(text, model, hostile_mode.name)
    assert text.count("<!--") == text.count("-->") == 1


@pytest.mark.parametrize("text", ["a --> b", "--->", "-", "a\nb\r\x00\ufffe", INJECTION])
def test_xml_comment_stays_one_comment(text):
    comment = xml_comment(text)
    body = comment[len("<!--"):-len("-->")]
    assert comment.startswith("<!--") and comment.endswith("-->")
    assert "--" not in body and not body.endswith("-") and "\n" not in body
    parse_xml(f"<r>{comment}</r>")


@pytest.mark.parametrize("clash", ["shanks", BASE_LINK])
def test_duplicate_link_names_are_refused(clash):
    base = load_model("chain2")
    ss = base.mode("ss")
    links = tuple(dataclasses.replace(lk, name=clash) for lk in ss.links) if clash != BASE_LINK else \
        (dataclasses.replace(ss.links[0], name=BASE_LINK),) + ss.links[1:]
    model = dataclasses.replace(base, modes=(dataclasses.replace(ss, links=links),))
    with pytest.raises(ModelError, match=f"link name '{clash}' is used twice in the URDF"):
        mode_urdf(model, "ss")


def test_a_link_named_base_is_refused_by_export_urdf(tmp_path, capsys, monkeypatch):
    clash = tmp_path / "clash.toml"
    clash.write_text(CHAIN2.replace('name = "upper"', f'name = "{BASE_LINK}"', 1))
    load_model(clash)  # a valid model: only its URDF would have two links named base
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    cli_refuses(["export-urdf", "--model", str(clash), "--mode", "ss", "-o", str(work / "out" / "x.urdf")],
                "chain2 mode ss: link name 'base' is used twice in the URDF", work, capsys)

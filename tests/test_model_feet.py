"""Foot tables (hybridwalk.model.feet): every walking model ships its foot; COMAN's is the foot the
package used before tables existed; bad tables are refused with one line naming the field."""

from __future__ import annotations

import pytest

from hybridwalk.errors import ModelError
from hybridwalk.model import load_model, planar_chain
from hybridwalk.model.feet import FootGeometry, foot_geometry, foot_path, foot_table, load_foot

GOOD = """format = "hybridwalk-foot"
format_version = 1
model = "coman"
sole_height = 0.09
toe = 0.13
heel = 0.07
[basis]
sole_height = "DATA a"
toe = "DATA b"
heel = "DATA c"
"""


def test_coman_foot_is_the_paper_foot():
    assert foot_geometry(load_model("coman")) == FootGeometry(0.09, 0.13, 0.07)


@pytest.mark.parametrize("name, foot", [("g1", (0.052558, 0.12, 0.05)), ("romeo", (0.0684, 0.155, 0.089))])
def test_new_robots_ship_their_foot(name, foot):
    assert foot_geometry(load_model(name)) == FootGeometry(*foot)


def test_a_model_without_a_table_is_refused():
    model = planar_chain(3)
    assert foot_path(model) is None
    with pytest.raises(ModelError, match="ships no foot geometry"):
        foot_geometry(model)


@pytest.mark.parametrize("edit, fragment", [
    (("hybridwalk-foot", "hybridwalk-feet"), "format must be"),
    (('model = "coman"', 'model = "g1"'), "model must be 'coman'"),
    (("toe = 0.13", "toe = -0.13"), "toe must be in [0, 2] m"),
    (("heel = 0.07\n", ""), "heel is missing"),
    (('toe = "DATA b"', 'toe = " "'), "basis.toe must say where"),
    (("[basis]", "shoe = 1\n[basis]"), "shoe is not a known field"),
])
def test_bad_foot_tables_are_refused(tmp_path, edit, fragment):
    path = tmp_path / "coman.toml"
    path.write_text(GOOD.replace(*edit), encoding="utf-8")
    with pytest.raises(ModelError, match="coman.toml: .*" + fragment.replace("[", r"\[").replace("]", r"\]")):
        load_foot(path, load_model("coman"))
    path.write_text(GOOD, encoding="utf-8")
    table = load_foot(path, load_model("coman"))
    assert (table.foot, table.walk) == (FootGeometry(0.09, 0.13, 0.07), {})


WALK = '[walk]\nstep_length = 0.1\nknee_bend = 0.5\nbasis = { step_length = "ESTIMATE: a", knee_bend = "ESTIMATE: b" }\n'


def test_walk_defaults_are_read_with_their_basis(tmp_path):
    path = tmp_path / "coman.toml"
    path.write_text(GOOD + WALK, encoding="utf-8")
    table = load_foot(path, load_model("coman"))
    assert table.walk == {"step_length": 0.1, "knee_bend": 0.5}
    assert table.walk_basis == {"step_length": "ESTIMATE: a", "knee_bend": "ESTIMATE: b"}
    for edit, fragment in ((("knee_bend = 0.5", "knee_bend = 3.0"), r"walk.knee_bend must be in \[0, 2\] rad"),
                           ((', knee_bend = "ESTIMATE: b"', ""), "walk.basis.knee_bend is missing"),
                           (("knee_bend = 0.5", "n_steps = 3"), "walk.n_steps is not a known field")):
        path.write_text(GOOD + WALK.replace(*edit), encoding="utf-8")
        with pytest.raises(ModelError, match=fragment):
            load_foot(path, load_model("coman"))


def test_romeo_walks_by_its_own_defaults():
    """Romeo's table shortens the walk to fit its ankle range; G1 and COMAN give none."""
    assert foot_table(load_model("romeo")).walk == {"step_length": 0.12, "swing_height": 0.03, "knee_bend": 0.5}
    assert foot_table(load_model("g1")).walk == foot_table(load_model("coman")).walk == {}

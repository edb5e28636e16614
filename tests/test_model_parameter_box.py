"""Parameter intervals: inline {nominal, lo, hi} values, parameter-box files, mode boxes."""

import copy
import tomllib
from importlib import resources

import pytest

from hybridwalk.errors import ModelError
from hybridwalk.model.chain import load_model, model_from_dict
from hybridwalk.model.parameter_box import apply_parameter_box, load_parameter_box, mode_box


def _pendulum():
    return tomllib.loads(resources.files("hybridwalk").joinpath("data", "models", "pendulum1.toml").read_text())


def test_inline_interval_keeps_nominal_and_digest():
    d = _pendulum()
    d["modes"]["ss"]["links"][0]["mass"] = {"nominal": 1.0, "lo": 0.9, "hi": 1.1}
    d["modes"]["ss"]["drives"][0]["P"] = {"nominal": 400.0, "lo": 360.0, "hi": 440.0}
    m = model_from_dict(d)
    nominal = load_model("pendulum1")
    assert m.digest == nominal.digest and m.to_dict() == nominal.to_dict()
    b = mode_box(m, "ss")
    assert b.nominal.links[0].mass == 1.0 and (b.lo.links[0].mass, b.hi.links[0].mass) == (0.9, 1.1)
    assert (b.lo.drives[0].P, b.hi.drives[0].P) == (360.0, 440.0)
    assert b.corner(P="lo").drives[0].P == 360.0 and b.corner(P="lo").links[0].mass == 1.0
    assert b.to_record() == {"links": {"rod": {"mass": [0.9, 1.1]}}, "drives": {"pivot_motor": {"P": [360.0, 440.0]}}}


@pytest.mark.parametrize("value, why", [
    ({"nominal": 1.0, "lo": 1.2, "hi": 1.1}, "must have lo <= hi"),
    ({"nominal": 1.3, "lo": 0.9, "hi": 1.1}, "must have lo <= nominal <= hi"),
    ({"nominal": float("nan"), "lo": 0.9, "hi": 1.1}, "nominal must be finite"),
    ({"nominal": 1.0, "lo": float("-inf"), "hi": 1.1}, "lo must be finite"),
    ({"nominal": 1.0, "lo": "a", "hi": 1.1}, "lo must be a number"),
    ({"nominal": 1.0, "lo": 0.9}, "hi is missing"),
    ({"nominal": 1.0, "lo": 0.9, "hi": 1.1, "mid": 1}, "mid is not a known field"),
    ({"nominal": 1.0, "lo": -1.0, "hi": 1.1}, "lo must be > 0"),
    ([0.9, 1.1], "must be a number or a {nominal, lo, hi} table"),
    (list(range(100_000)), "must be a number or a {nominal, lo, hi} table"),
    ("1.0", "must be a number or a {nominal, lo, hi} table"),
])
def test_hostile_intervals_are_one_line_errors(value, why):
    d = _pendulum()
    d["modes"]["ss"]["links"][0]["mass"] = value
    with pytest.raises(ModelError, match="modes.ss.links") as e:
        model_from_dict(d, label="p.toml")
    assert why in str(e.value) and "\n" not in str(e.value) and len(str(e.value)) < 300


def test_coman_box_file():
    nominal = load_model("coman")
    m = load_parameter_box("coman", nominal)
    assert m.digest == nominal.digest and m.to_dict() == nominal.to_dict()
    rss, lss, ds = (mode_box(m, k) for k in ("rss", "lss", "ds"))
    assert rss.ends("links", "N")[0].tolist() == [0.1] * 6 and ds.ends("links", "N")[1].tolist() == [0.6] * 3
    assert lss.to_record() == rss.to_record()                                   # a mirror: its source's box
    trunk = rss.to_record()["links"]["trunk"]
    assert trunk["mass"] == [4.562836542, 9.935583] and trunk["com_along"][1] == 0.219261
    shank = rss.to_record()["links"]["support_shank"]["mass"]
    assert shank == pytest.approx([0.95 * 2.13973921, 1.05 * 2.13973921])
    assert rss.ends("drives", "P")[0] == pytest.approx(0.9 * 395.46)


def _box(**entry):
    return {"format": "hybridwalk-parameter-box", "format_version": 1, "model": "pendulum1",
            "interval": [{"basis": "test", **entry}]}


@pytest.mark.parametrize("data, why", [
    (_box(field="mass", rel=0.1) | {"model": "coman"}, "but the model is 'pendulum1'"),
    (_box(field="axis", rel=0.1), "must be one of"),
    (_box(field="mass"), "must give either rel or both lo and hi"),
    (_box(field="mass", rel=0.1, lo=0.5, hi=2.0), "must give either rel or both lo and hi"),
    (_box(field="mass", rel=1.5), "rel must be in"),
    (_box(field="mass", lo=2.0, hi=0.5), "must have lo <= hi"),
    (_box(field="mass", lo=1.5, hi=2.0), "must contain the nominal value 1.0"),
    (_box(field="mass", lo=float("nan"), hi=2.0), "must be finite"),
    (_box(field="mass", rel=0.1, names=["nope"]), "names no name of the model"),
    (_box(field="mass", rel=0.1, modes=["ds"]), "names no mode of the model"),
    (_box(field="P", rel=0.1) | {"interval": [{"field": "P", "rel": 0.1, "basis": "x"}] * 300}, "more than the limit"),
])
def test_hostile_box_files(data, why):
    with pytest.raises(ModelError) as e:
        apply_parameter_box(copy.deepcopy(data), load_model("pendulum1"), label="box.toml")
    assert why in str(e.value) and str(e.value).startswith("box.toml: ") and "\n" not in str(e.value)

"""hybridwalk.campaign: sampling a parameter box, per-sample certificates and walks, on Dask."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from hybridwalk.campaign import (CampaignOptions, campaign_files, campaign_table, check_scheduler_address,
                                 evaluate_sample, run_campaign, sample_parameters)
from hybridwalk.cli import main
from hybridwalk.errors import OptionError
from hybridwalk.model.chain import load_model
from hybridwalk.model.gains import Gains, ModeGains, load_gains
from hybridwalk.model.parameter_box import apply_parameter_box, load_parameter_box
from hybridwalk.per_mode.theorems import uniform_K1_for_lambda


def _box(model: str, *entries: dict) -> dict:
    return {"format": "hybridwalk-parameter-box", "format_version": 1, "model": model, "description": "test",
            "interval": list(entries)}


@pytest.fixture(scope="module")
def chain2():
    """The two-link chain with its masses +-20 % and P +-10 %, and gains whose lambda_min(T) is
    22: the theorem holds on part of the box only (condition (a'), whose margin the masses move)."""
    nominal = load_model("chain2")
    model = apply_parameter_box(_box("chain2", {"field": "mass", "rel": 0.2, "basis": "test"},
                                     {"field": "P", "rel": 0.1, "basis": "test"}), nominal)
    mode = nominal.mode("ss")
    K1 = uniform_K1_for_lambda(mode, 22.0)
    g = ModeGains(np.full(2, K1), np.full(2, 0.5), np.full(2, 0.1))
    return model, Gains("chain2", {"ss": g}, {}, "test gains")


def test_samples_lie_in_the_box_and_do_not_depend_on_their_number(chain2):
    model, gains = chain2
    few = sample_parameters(model, gains, CampaignOptions(samples=3, walk_seconds=0))
    many = sample_parameters(model, gains, CampaignOptions(samples=8, walk_seconds=0))
    assert [s.values for s in few] == [s.values for s in many[:3]]
    lo = {(u.part, u.index, u.field): u.lo for u in model.intervals}
    hi = {(u.part, u.index, u.field): u.hi for u in model.intervals}
    for s in many:
        mode = s.model.mode("ss")
        for (part, i, field), a in lo.items():
            v = getattr(getattr(mode, part)[i], field)
            assert a <= v <= hi[(part, i, field)]
        assert s.model.intervals == () and s.model.digest != model.digest
    assert len({s.values["ss.links.lower.mass"] for s in many}) == len(many)   # they differ


def test_one_position_serves_a_named_drive_in_every_mode_and_a_mirror_takes_its_source():
    coman = load_parameter_box("coman", load_model("coman"))
    gains = load_gains(None, load_model("coman"))
    for s in sample_parameters(coman, gains, CampaignOptions(samples=4, walk_seconds=0)):
        ds, rss, lss = (s.model.mode(m) for m in ("ds", "rss", "lss"))
        for d in rss.drives:   # the same motor in DS and in single support: one stiffness
            assert d.P == next(x.P for x in ds.drives if x.name == d.name)
        assert next(lk for lk in ds.links if lk.name == "trunk").mass == \
            next(lk for lk in rss.links if lk.name == "trunk").mass
        assert (lss.links, lss.drives) == (rss.links, rss.drives)


def test_a_sample_is_what_certify_computes_for_that_robot(chain2, tmp_path):
    """The sample's alpha and verdict equal a fresh alpha_bound on the same chain built
    independently (the sampled values written into a model file of its own)."""
    from hybridwalk.bounds.alpha import alpha_bound
    from hybridwalk.derivation.symbolic import derive

    model, gains = chain2
    options = CampaignOptions(samples=2, walk_seconds=0, alpha_tol=1e-3)
    s = sample_parameters(model, gains, options)[1]
    r = evaluate_sample(s, options)
    from importlib import resources

    masses = iter(lk.mass for lk in s.model.mode("ss").links)
    stiffness = iter(d.P for d in s.model.mode("ss").drives)
    text = resources.files("hybridwalk").joinpath("data", "models", "chain2.toml").read_text()
    lines = [f"mass = {next(masses)!r}" if ln.startswith("mass = ") else f"P = {next(stiffness)!r}"
             if ln.startswith("P = ") else ln for ln in text.splitlines()]
    path = tmp_path / "sampled.toml"
    path.write_text("\n".join(lines) + "\n")
    again = load_model(path)
    a = alpha_bound(derive(again, "ss"), "limits", tol=1e-3)
    assert r.alpha_upper["ss"] == pytest.approx(a.upper, rel=2e-3)


def test_twenty_samples_on_a_two_worker_local_cluster_give_the_sequential_table(chain2):
    model, gains = chain2
    options = CampaignOptions(samples=20, walk_seconds=0, alpha_tol=1e-3)
    alone = run_campaign(model, gains, options)
    spread = run_campaign(model, gains, options, workers=2)
    assert campaign_table(alone) == campaign_table(spread)
    assert "LocalCluster" in spread.where and alone.where == "in process"
    verdicts = {r.theorems["ss"] for r in alone.results}
    assert verdicts == {"certified", "not_found"}   # the box straddles condition (a): the test can fail


def test_an_existing_cluster_by_address_gives_the_same_table(chain2):
    from distributed import LocalCluster

    model, gains = chain2
    options = CampaignOptions(samples=4, walk_seconds=0)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        remote = run_campaign(model, gains, options, scheduler=cluster.scheduler_address)
    assert campaign_table(remote) == campaign_table(run_campaign(model, gains, options))
    assert cluster.scheduler_address in remote.where


def test_a_box_certified_by_intervals_has_no_failing_sample_and_a_contradiction_is_flagged(chain2, monkeypatch):
    import hybridwalk.campaign as campaign

    nominal = load_model("chain2")
    narrow = apply_parameter_box(_box("chain2", {"field": "mass", "rel": 0.02, "basis": "test"}), nominal)
    K1 = uniform_K1_for_lambda(nominal.mode("ss"), 60.0)          # well above alpha over the narrow box
    gains = Gains("chain2", {"ss": ModeGains(np.full(2, K1), np.full(2, 0.5), np.full(2, 0.1))}, {}, "test")
    options = CampaignOptions(samples=6, walk_seconds=0, interval=True)
    ok = run_campaign(narrow, gains, options)
    assert ok.interval == {"ss": "certified"} and ok.agreement == "certified"
    assert all(r.theorems["ss"] == "certified" for r in ok.results)

    real = campaign.evaluate_sample

    def wrong(sample, options):   # a sample that (wrongly) fails where the box is certified
        r = real(sample, options)
        return dataclasses.replace(r, theorems={"ss": "not_found"}) if sample.index == 2 else r
    monkeypatch.setattr(campaign, "evaluate_sample", wrong)
    bad = run_campaign(narrow, gains, options)
    assert bad.agreement == "check_failed" and bad.disagreements == (
        "sample 2: ss fails its theorem, but ss is certified over the box",)


def test_the_walk_of_a_degenerate_box_is_the_robots_own_walk():
    """A box of zero width samples COMAN itself: the in-memory functions' MuJoCo walk equals the
    walk of the committed derivations (hybridwalk.walks), number for number."""
    from pathlib import Path

    from hybridwalk.walk.artifacts import open_artifacts
    from hybridwalk.walk.closed_loop import PhysicalOptions, simulate_physical, summarize_physical
    from hybridwalk.walk.trajectory import WalkOptions, plan_walk
    from hybridwalk.walks import PHYSICAL_PLANTS

    coman = load_model("coman")
    gains = load_gains(None, coman)
    point = apply_parameter_box(_box("coman", {"field": "P", "rel": 0.0, "basis": "zero width"}), coman)
    options = CampaignOptions(samples=1, walk_seconds=4.0)
    r = evaluate_sample(sample_parameters(point, gains, options)[0], options)
    artifacts = open_artifacts(coman, Path(__file__).parents[1] / "derivations" / "coman")
    walk = plan_walk(artifacts, WalkOptions.for_duration(4.0))
    sim = PHYSICAL_PLANTS["mujoco"](coman)
    result = simulate_physical(artifacts, gains, walk, sim, PhysicalOptions(ds_reference="per_leg"))
    summary = summarize_physical(result, walk, sim.biped, coman)
    assert r.walk == "numerical" and r.walk_completed and r.single_supports >= 1
    assert r.tracking_error_rad == pytest.approx(summary["tracking_error_rad"]["max"], rel=1e-9)
    assert r.theorems == {"ds": "certified", "lss": "certified", "rss": "certified"}


def test_files_are_deterministic(chain2):
    model, gains = chain2
    options = CampaignOptions(samples=5, walk_seconds=0)
    a, b = (campaign_files(run_campaign(model, gains, options)) for _ in range(2))
    assert a == b
    summary = json.loads(a["summary.json"])
    assert summary["samples"] == 5 and a["samples.csv"].decode().count("\n") == 6
    assert a["certified_fraction.png"].startswith(b"\x89PNG")


@pytest.mark.parametrize("address", ["localhost", "tcp://", "http://x:1", "tcp://a b:1", "x" * 300])
def test_scheduler_addresses_are_checked(address):
    with pytest.raises(OptionError):
        check_scheduler_address(address)


@pytest.mark.parametrize("args, message", [
    (["--scheduler", "nowhere"], "not a Dask scheduler address"),
    (["--walk-seconds", "1"], "walk_seconds must be 0"),
    (["--gain-spread", "1.5"], "must be a finite number in [0, 0.9]"),
    (["--gain-spread", "nan"], "must be a finite number in [0, 0.9]"),
    (["--walk-seconds", "inf"], "must be a finite number in [0, 60] s"),
    (["--samples", "0"], "must be an integer in [1, 100000]"),
    (["--parameter-box", "no-such-box"], "no such parameter-box file"),
    ([], "no parameter intervals"),
])
def test_hostile_options_are_one_line_and_exit_2(args, message, tmp_path, capsys):
    try:
        status = main(["campaign", "--out", str(tmp_path), "--workers", "0", *args])
    except SystemExit as exc:   # argparse's own refusals
        status = exc.code
    assert status == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not (tmp_path / "campaign").exists()


def test_the_command_writes_its_folder(tmp_path, capsys):
    box = tmp_path / "box.toml"
    box.write_text('format = "hybridwalk-parameter-box"\nformat_version = 1\nmodel = "chain2"\n'
                   'description = "t"\n[[interval]]\nfield = "mass"\nrel = 0.1\nbasis = "t"\n')
    gains = tmp_path / "g.toml"
    gains.write_text('format = "hybridwalk-gains"\nformat_version = 1\nmodel = "chain2"\n'
                     '[modes.ss]\nK1 = [5.0, 5.0]\nK2 = [0.5, 0.5]\nK3 = [0.1, 0.1]\n')
    argv = ["campaign", "--model", "chain2", "--parameter-box", str(box), "--gains", str(gains),
            "--samples", "3", "--walk-seconds", "0", "--workers", "0", "--out", str(tmp_path / "out")]
    assert main(argv) == 0
    folder = tmp_path / "out" / "campaign" / "chain2"
    assert sorted(p.name for p in folder.iterdir()) == ["certified_fraction.png", "samples.csv", "summary.json"]
    assert "3 samples (in process" in capsys.readouterr().out

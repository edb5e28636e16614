"""hybridwalk.walks: the walks the pipeline runs."""

from __future__ import annotations

import pytest

from hybridwalk.errors import OptionError
from hybridwalk.model import load_model
from hybridwalk.model.gains import load_gains
from hybridwalk.walk import MAX_DURATION_S
from hybridwalk.walks import simulate_physical_walk, simulate_walk


@pytest.mark.parametrize("duration", [0.0, -1.0, MAX_DURATION_S * 1.01, float("nan"), "10"])
@pytest.mark.parametrize("run", [simulate_walk, simulate_physical_walk])
def test_a_duration_outside_the_bound_is_refused_before_anything_is_written(run, duration, tmp_path):
    """Both walks keep their time series in memory: the one bound on the duration, before any work."""
    model = load_model("coman")
    with pytest.raises(OptionError, match=rf"duration must be in \(0, {MAX_DURATION_S:g}\] s"):
        run(model, load_gains(None, model), duration, out=tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_physical_walk_folders_name_a_feedforward_only_when_there_is_one():
    """The paper law's folders (what ``report`` reads, committed in certificates/) keep their names;
    a feedforward's run goes beside them instead of overwriting them."""
    from hybridwalk.walk.physical_outputs import physical_walk_folder

    assert physical_walk_folder("mujoco", "per_leg") == physical_walk_folder("mujoco", "per_leg", "none") \
        == "walk-mujoco-per_leg"
    assert physical_walk_folder("rigid", "average", "rates") == "walk-rigid-average-ff-rates"
    assert len({physical_walk_folder("mujoco", "average", ff) for ff in ("none", "motor", "rates")}) == 3


@pytest.mark.slow
def test_the_walks_record_their_feedforward(tmp_path):
    """simulate_walk and simulate_physical_walk (MuJoCo) with a feedforward: the summaries say so,
    and the physical walk's files are in walk-mujoco-average-ff-motor/coman."""
    pytest.importorskip("mujoco")
    from conftest import ROOT

    model = load_model("coman")
    gains = load_gains(None, model)
    run = simulate_walk(model, gains, 1.75, out=tmp_path, derivations=ROOT / "derivations", timeseries=False,
                        feedforward="rates")
    assert run.summary["feedforward"] == "rates" and run.directory == tmp_path / "walk" / "coman"
    folder, summary = simulate_physical_walk(model, gains, 1.75, out=tmp_path, derivations=ROOT / "derivations",
                                             timeseries=False, feedforward="motor")
    assert folder == tmp_path / "walk-mujoco-average-ff-motor" / "coman" and summary["feedforward"] == "motor"
    assert (folder / "summary.json").is_file() and not (tmp_path / "walk-mujoco-average").exists()

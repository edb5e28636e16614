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

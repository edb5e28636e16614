"""hybridwalk.report.tube: the funnel's section says what tube.json proves, and no more."""

from hybridwalk.report.markup import markdown
from hybridwalk.report.tube import figure_funnel, tube_blocks

RECORD = {"verdict": "certified", "windows": 20, "options": {"per_ms": 10, "radius": 1e-4, "decay": 2.0},
          "claim": "For the RSS mode model ... Not covered: the rest of the gait.", "joints": ["a", "b"],
          "start_half_width": [1e-5, 2e-5], "half_width_max": [1.1e-5, 2.2e-5], "nominal_lag_max": [0.01, 0.3],
          "tracking_bound_max": [0.010011, 0.300022], "simulated_error_max": [0.0101, 0.3], "t0": 5.4, "t1": 5.402,
          "voltage_max": [3.0, 9.0], "rate_max": -0.4, "defect_max": 3e-5,
          "normal_force_min": 150.0, "friction_needed_max": 0.2, "cop_margin_min": [0.09, 0.08],
          "cop_margin_windows": [[0.1, 0.09], [0.09, 0.08]], "foot": {"sole_height": 0.09, "heel": 0.07, "toe": 0.13},
          "simulated_cop": [0.025, 0.03, 0.035]}


def test_a_certified_record_gives_the_claim_the_table_and_where_the_sampled_walk_leaves_it():
    text = markdown(tube_blocks(RECORD, 24.0))
    assert "certified. For the RSS mode model ... Not covered: the rest of the gait." in text
    assert "| a | 1e-05 | 1.1e-05 | 0.01 | 0.01001 | 0.0101 |" in text
    assert "exceeds the bound at a (0.0101 against 0.01001 rad)" in text and " b (" not in text
    assert "over 2 ms of one single-support phase" in text and "9 V against the drive limit 24 V" in text
    assert "normal force stays at or above 150 N and needs a friction coefficient of at most 0.2" in text
    assert ("its centre of pressure (the held foot's moment balance) stays at least 90 mm ahead of the heel and 80 mm "
            "behind the toe over the funnel (enclosed between 20 and 50 mm ahead of the ankle, at most 30 mm wide over "
            "one window; the chain walk's, at its 3 samples, from 25 to 35 mm; the foot from -70 to 130 mm): in the "
            "model the held foot does not tip") in text
    assert "is an assumption" not in text


def test_a_centre_of_pressure_not_proved_within_the_sole_says_by_how_much():
    rec = dict(RECORD, cop_margin_min=[0.01, -0.004], cop_margin_windows=[[0.05, 0.01], [0.01, -0.004]])
    text = markdown(tube_blocks(rec))
    assert "is not proved within the sole over the funnel: its enclosure reaches 4 mm beyond the toe (" in text
    assert "so that the held foot does not tip is an assumption there." in text
    rec = dict(RECORD, cop_margin_min=[None, None])
    assert "its centre of pressure is not bounded, so that the held foot does not tip is an assumption" in \
        markdown(tube_blocks(rec))


def test_a_record_without_a_funnel_gives_its_reason_and_no_table():
    rec = dict(RECORD, verdict="not_found", claim="No funnel: window 3 leaves the box. Nothing is claimed for this stretch.")
    text = markdown(tube_blocks(rec))
    assert "not_found. No funnel: window 3 leaves the box. Nothing is claimed" in text and "| joint |" not in text


def test_the_funnel_figure_is_a_png_of_the_record():
    rec = dict(RECORD, check={"t": [5.4, 5.401, 5.402]}, half_width_windows=[[1e-5, 2e-5], [1.1e-5, 2.2e-5]],
               simulated_t=[5.4, 5.401, 5.402], simulated_deviation=[[0.0, 0.0], [1e-4, 2e-6], [3e-4, 1e-5]])
    png = figure_funnel(rec)
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and png == figure_funnel(rec)     # deterministic


def test_a_funnel_whose_normal_force_may_vanish_says_so():
    rec = dict(RECORD, normal_force_min=-94.0, friction_needed_max=None)
    text = markdown(tube_blocks(rec))
    assert "normal force is not proved positive over the funnel (lower bound -94 N)" in text


def test_the_box_is_described_as_the_record_says_it_was_shaped():
    uniform = markdown(tube_blocks(RECORD))
    assert "box half-width 0.0001 in scaled coordinates" in uniform and "fitted" not in uniform
    fitted = markdown(tube_blocks(dict(RECORD, options=dict(RECORD["options"], box="fitted"))))
    assert "box fitted to the funnel's ellipsoids, largest half-width 0.0001 in scaled coordinates" in fitted


PLANTS = {"rigid": {"plant": "rigid", "verdict": "numerical", "count": 20, "every": 1, "t": [5.4005, 5.401],
                    "worst": [0.58, 0.44], "distance": [[1e-6, 2e-6], [2e-6, 3e-6]], "events": {}, "sink_max": 1e-15,
                    "tilt_max": 1e-15, "slide_max": 5e-16},
          "mujoco": {"plant": "mujoco", "verdict": "numerical", "count": 200, "every": 10, "t": [5.401, 5.402],
                     "worst": [2.5, 4.13], "distance": [[1e-5, 2e-5], [3e-5, 9e-5]], "events": {"support_heel": 3},
                     "sink_max": 2.3e-4, "tilt_max": 8.2e-5, "slide_max": 2.9e-5},
          "mujoco_stiff": {"plant": "mujoco_stiff", "verdict": "numerical", "count": 200, "every": 1,
                           "t": [5.4005, 5.401], "worst": [0.61, 0.47], "distance": [[1e-6, 2e-6], [2e-6, 3e-6]],
                           "events": {}, "sink_max": 3.6e-6, "tilt_max": 2e-6, "slide_max": 3.1e-6}}


def test_the_physical_plants_worst_ratios_are_stated_beside_the_proof_and_drawn():
    rec = dict(RECORD, plants=PLANTS)
    text = markdown(tube_blocks(rec))
    assert ("hybridwalk's rigid plant (20 runs, observed at every window node): worst ratio 0.58 (a), inside the "
            "funnel; no contact event, FSM switch or saturation") in text
    assert ("MuJoCo (the walks' contact) (200 runs, observed at the nodes 1 ms apart (its steps)): worst ratio 4.13 "
            "(b), outside it by up to 4.13 times its half-width; runs with support_heel (3); the support foot sank at "
            "most 0.23 mm, turned 8.2e-05 rad and slid 0.029 mm") in text
    assert ("MuJoCo with a stiff contact (1 ms, 0.1 ms steps) (200 runs, observed at every window node): worst ratio "
            "0.61 (a), inside the funnel; no contact event, FSM switch or saturation; the support foot sank at most "
            "0.0036 mm") in text
    assert "(simulations beside the proof, not part of it)" in text and "physical plants' worst distances" in text
    assert "physical plants" not in markdown(tube_blocks(RECORD))          # a record without them: no words
    absent = dict(rec, plants=dict(PLANTS, mujoco={"plant": "mujoco", "verdict": "not_run", "message": "no mujoco"}))
    assert "MuJoCo (the walks' contact): not run (no mujoco)" in markdown(tube_blocks(absent))
    base = dict(rec, check={"t": [5.4, 5.401, 5.402]}, half_width_windows=[[1e-5, 2e-5], [1.1e-5, 2.2e-5]],
                simulated_t=[5.4, 5.401, 5.402], simulated_deviation=[[0.0, 0.0], [1e-4, 2e-6], [3e-4, 1e-5]])
    png = figure_funnel(base)
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and png == figure_funnel(base) and png != figure_funnel(dict(base, plants={}))

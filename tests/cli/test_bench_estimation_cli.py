"""``codesign bench estimation``: the sensing planner's estimates against each episode's truth."""

from __future__ import annotations

import json
import math

from codesign.cli.main import main


def test_the_table_measures_flags_friction_and_the_centre_of_mass(capsys):
    rc = main(["bench", "estimation", "--legs", "12", "--bodies", "1", "--episodes", "2", "--duration-s", "0.3",
               "--setting", "samples=4", "--setting", "horizon_s=0.2", "--setting", "knots=2",
               "--json"])  # the planner's defaults: legs, friction and the centre of mass
    assert rc == 0
    (row,) = json.loads(capsys.readouterr().out)
    assert row["n_legs"] == 12 and row["episodes"] == 2 and row["working_legs"] + row["failed_legs"] == 24
    assert 0.0 <= row["share_working_flagged"] <= 1.0 and row["core_seconds_per_sim_s"] > 0
    # Every episode draws its centre of mass in the +-5 cm box: an offset and an error, both in it.
    assert 0.0 < row["median_com_offset_m"] <= math.sqrt(3) * 0.05
    assert 0.0 <= row["median_com_error_m"] <= 2 * math.sqrt(3) * 0.05
    assert 0.0 <= row["median_friction_error"] <= 0.7
    # The last failed leg's flag: within the episode, and late exactly where some were not in time.
    if row["share_flagged_ever"]:
        assert 0.0 < row["latest_flag_s"] <= 0.3 + 1e-9
        assert (row["latest_flag_s"] > row["flagged_within_s"] + 1e-9) == (row["share_flagged_in_time"] < row["share_flagged_ever"])
    else:
        assert row["latest_flag_s"] is None


def test_without_com_the_table_leaves_its_error_out(capsys):
    rc = main(["bench", "estimation", "--legs", "12", "--bodies", "1", "--episodes", "1", "--duration-s", "0.2",
               "--setting", "samples=4", "--setting", "horizon_s=0.2", "--setting", "knots=2",
               "--setting", "estimate=[legs, friction]", "--json"])
    assert rc == 0
    (row,) = json.loads(capsys.readouterr().out)
    assert row["median_com_error_m"] is None and row["median_com_offset_m"] is None

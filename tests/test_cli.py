"""The ftmas command line: scenarios, show, design (verified, with the paper's printed gains), reproduce."""

import json

import numpy as np
import pytest

import ftmas_env
from ftmas_env.cli import main


def test_scenarios_and_show(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    assert all(sid in out for sid in ftmas_env.list_scenarios())
    assert main(["show", "paper-v0"]) == 0
    assert json.loads(capsys.readouterr().out)["id"] == "paper-v0"


@pytest.mark.parametrize("scenario_id", ["paper-v0", "paper-distributed-v0"])
def test_design_prints_verified_gains_and_bounds(scenario_id, capsys):
    assert main(["design", scenario_id]) == 0
    out = capsys.readouterr().out
    for text in ("LMI (12)", "P1 =", "G = 1/2 P1^-1 C^T", "K = -B^T P2", "smallest certified c2", "observer T1 (32)",
                 "reaching time", "d1 condition (31)", "The printed P1 is not symmetric"):
        assert text in out
    assert main(["design", scenario_id, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["observer"]["lmi_max_eig"] < 0 and all(v < 0 for v in data["sliding"]["lmi_max_eig"].values())


def test_infeasible_design_names_the_lmi(tmp_path, capsys):
    """A strongly unstable mode seen through a tiny output: (A, C) detectable, LMI (12) infeasible for kappa <= 1000."""
    d = ftmas_env.get_scenario("paper-v0").to_dict()
    d.update(id="hard-v0", agent={"A": [[50.0]], "B": [[1.0]], "C": [[0.01]], "F": [[0.0]], "Phi": [[0.0]]},
             leader={"S": [[0.0]], "v0": [1.0], "gamma_map": [[[1.0]]], "theta0": [0.0]},
             ftb=dict(d["ftb"], R=[[1.0]], c1=20.0, c2=100.0, delta=4.0), init=dict(d["init"], w0=[0.0]),
             info=dict(d["info"], message_size=1))
    path = tmp_path / "hard.json"
    path.write_text(json.dumps(d))
    assert main(["design", str(path)]) == 1
    err = capsys.readouterr().err
    assert "LMI (12)" in err and "infeasible" in err and "kappa" in err


def test_reproduce_writes_figures_and_tables(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path), "--scenarios", "paper-matched-v0", "--horizon", "5"]) == 0
    for name in ("paper-matched-v0_figure2.png", "paper-matched-v0_figure3.png", "reproduction.md",
                 "reproduction.json"):
        assert (tmp_path / name).exists()
    (row,) = json.loads((tmp_path / "reproduction.json").read_text())
    assert row["paper_observer_s"] == 0.32 and row["paper_tracking_s"] == 89.39
    assert row["observer_settling_time_s"] <= row["T1_bound_s"] and np.isfinite(row["tracking_settling_time_s"])
    assert "matched" in (tmp_path / "reproduction.md").read_text()

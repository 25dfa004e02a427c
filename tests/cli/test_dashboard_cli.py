"""``codesign dashboard``: optuna-dashboard on a study's journal, checked through its HTTP API and in Chromium."""

from __future__ import annotations

import json
import subprocess
import sys
import urllib.request

import pytest

from codesign.cli.main import main
from fake_study import make_study


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    return make_study(tmp_path_factory.mktemp("dash"), name="dash-demo", n_trials=10)


@pytest.fixture
def dashboard(study):
    """A running ``codesign dashboard`` on a free port: (base URL, study URL)."""
    pytest.importorskip("optuna_dashboard", reason="optuna-dashboard is not installed (pip install -e '.[dashboard]')")
    proc = subprocess.Popen([sys.executable, "-m", "codesign.cli.main", "dashboard", str(study), "--port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline().strip()
        if not line:
            pytest.fail(f"codesign dashboard printed nothing; stderr: {proc.stderr.read()}")
        assert line.startswith("optuna-dashboard: study 'dash-demo' at http://127.0.0.1:")
        assert line.endswith(" (Ctrl-C stops it)")
        url = line.split(" at ", 1)[1].split(" ", 1)[0]
        yield url.split("/dashboard/", 1)[0], url
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def _get(url: str):
    with urllib.request.urlopen(url, timeout=30) as r:
        return json.loads(r.read())


def test_api_shows_the_study_its_trials_and_readable_attributes(dashboard, study):
    import pandas as pd

    base, url = dashboard
    studies = _get(f"{base}/api/studies")["study_summaries"]
    assert [s["study_name"] for s in studies] == ["dash-demo"]
    study_id = studies[0]["study_id"]
    assert url == f"{base}/dashboard/studies/{study_id}"
    detail = _get(f"{base}/api/studies/{study_id}")
    trials = {t["number"]: t for t in detail["trials"]}
    table = pd.read_parquet(study / "trials.parquet")
    assert sorted(trials) == sorted(table["trial"])
    for row in table.itertuples():
        t = trials[row.trial]
        attrs = {a["key"]: a["value"] for a in t["user_attrs"]}
        assert t["state"].upper() == row.state
        assert float(attrs["surrogate.eta"]) == pytest.approx(row.eta)
        assert attrs["n_legs"] == str(row.n_legs)
        if row.state == "PRUNED":
            assert attrs["prune_reason"] == row.prune_reason and "flat.success_rate" not in attrs
        elif row.state == "COMPLETE":
            for task in ("flat", "payload"):
                assert 0.0 <= float(attrs[f"{task}.success_rate"]) <= 1.0
                assert float(attrs[f"{task}.tracking_error_mps"]) >= 0.0
    assert {"COMPLETE", "PRUNED"} <= set(table["state"])
    # Numeric attributes are sortable columns in the trials table.
    sortable = {a["key"]: a["sortable"] for a in detail["union_user_attrs"]}
    assert sortable["surrogate.eta"] and sortable["flat.success_rate"]


@pytest.mark.slow
def test_page_names_the_study_in_chromium(dashboard):
    from browser import dump_dom

    _, url = dashboard
    dom = dump_dom(url)
    assert "dash-demo" in dom, dom[-2000:]


def test_bad_folders_are_one_line_errors(tmp_path, capsys, study):
    assert main(["dashboard", str(tmp_path / "nowhere")]) == 2
    assert capsys.readouterr().err == f"codesign dashboard: error: {tmp_path / 'nowhere'}: a results folder, got no such folder\n"
    copy = tmp_path / "tables-only"
    copy.mkdir()
    (copy / "spec.yaml").write_bytes((study / "spec.yaml").read_bytes())
    assert main(["dashboard", str(copy)]) == 2
    assert capsys.readouterr().err == (f"codesign dashboard: error: {copy}: a results folder with its optuna.journal, "
                                       "got none (a committed results folder keeps only the tables)\n")


def test_a_busy_port_is_a_one_line_error(study, capsys):
    import socket

    pytest.importorskip("optuna_dashboard", reason="optuna-dashboard is not installed (pip install -e '.[dashboard]')")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert main(["dashboard", str(study), "--port", str(port)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"codesign dashboard: error: --port: cannot listen on 127.0.0.1:{port} (")
    assert err.endswith("); choose another port\n") and err.count("\n") == 1

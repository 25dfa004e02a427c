from __future__ import annotations

import pytest

from analysis_results_factory import write_results


@pytest.fixture(scope="session")
def results_dir(tmp_path_factory):
    """A contract-conforming results folder (read-only: copy it before changing files)."""
    return write_results(tmp_path_factory.mktemp("results") / "study")

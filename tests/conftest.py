"""Suite-wide test settings.

- BLAS runs single-threaded. The suite's arrays are tiny, and on a shared 2-core machine a
  multi-threaded OpenBLAS spin-waits for busy cores: ``thomson(32)`` (L-BFGS) takes 0.1 s with one
  thread and over 6 s with two when another job holds a core. Must be set before numpy loads.
- MuJoCo renders offscreen through EGL unless a display is present.
- Hypothesis runs derandomized (the project's determinism rule: a failure reproduces on every
  run and machine), without a deadline (shared machines time noisily) and without an example
  database in the checkout.
"""

import os
import sys
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
# Offscreen rendering tests: MuJoCo picks its OpenGL backend when first imported, so choose EGL
# (headless) before any test imports it; tests skip where no backend works.
if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402
from hypothesis import settings  # noqa: E402  (after the thread settings, which numpy reads on import)

# The shared test helpers (a fake results folder, study specs) are plain modules beside the tests that
# built them; every test directory may use them, whichever directory pytest collects first.
for _helpers in ("analysis", "study"):
    sys.path.insert(0, str(Path(__file__).resolve().parent / _helpers))

from analysis_results_factory import write_results  # noqa: E402

settings.register_profile("codesign", deadline=None, derandomize=True, database=None, print_blob=True)
settings.load_profile("codesign")


@pytest.fixture(scope="session")
def results_dir(tmp_path_factory):
    """A contract-conforming results folder (read-only: copy it before changing files)."""
    return write_results(tmp_path_factory.mktemp("results") / "study")


@pytest.fixture
def ctrl_c():
    """SIGINT raising KeyboardInterrupt, as in an interactive shell, whatever this process inherited:
    a suite started in the background (``nohup``, ``cmd &``) ignores SIGINT, and a test of what
    Ctrl-C does would then see nothing. The inherited handler comes back after the test."""
    import signal

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)

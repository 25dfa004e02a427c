"""Write the packaged Thomson layouts (``codesign/data/thomson.npz``) that ``thomson:N`` reads for
N in ``THOMSON_TABLE_LEGS`` at seed 0 and 12 starts, from the search itself (never the table).

    python experiments/thomson_table.py [OUT]

OUT defaults to ``codesign/data/thomson.npz``. The log (``experiments/output/thomson_table.log``) starts
with the commit and command and lists each layout's energy against the known minima.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

# One BLAS thread, as the CLI, its Ray workers and the test suite run: L-BFGS's floating-point path
# depends on the thread count (a multi-threaded BLAS gave thomson:20 in another orientation, and
# thomson:12 6e-7 away), and the table must hold the layouts the committed studies were run on.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import numpy as np  # noqa: E402 (after the thread settings, which numpy reads on import)

from codesign.morphology import KNOWN_THOMSON_MINIMA  # noqa: E402
from codesign.morphology.generators import THOMSON_TABLE, THOMSON_TABLE_LEGS, write_thomson_table  # noqa: E402

from provenance import announce  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str]) -> int:
    announce()
    out = Path(argv[1]) if len(argv) > 1 else ROOT / "codesign" / "data" / THOMSON_TABLE
    c0 = time.process_time()
    write_thomson_table(out)
    print(f"wrote {out}: {len(THOMSON_TABLE_LEGS)} layouts ({THOMSON_TABLE_LEGS.start}-{THOMSON_TABLE_LEGS.stop - 1} "
          f"legs) in {time.process_time() - c0:.1f} core-s")
    with np.load(out) as z:
        for n in THOMSON_TABLE_LEGS:
            known = KNOWN_THOMSON_MINIMA.get(n)
            gap = f", known minimum {known:.9f} ({float(z[f'e{n}']) - known:+.1e})" if known else ""
            print(f"  {n} legs: energy {float(z[f'e{n}']):.9f}{gap}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))

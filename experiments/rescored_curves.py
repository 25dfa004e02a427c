"""Table the learning curves of controllers a rescore trained before ``codesign rescore`` tabled them
(they were kept only in each saved policy's meta): ``learning_curves.parquet`` gains them beside the
study's own, and ``rescored_learning_curves.parquet`` holds them.

    python experiments/rescored_curves.py RESULTS_DIR NAME [NAME ...]

For v2: ``python experiments/rescored_curves.py results/redundancy-small-v2 cmaes-per-body`` (the
payload and terrain policies; its flat and leg-failure rows replay the study's policies and learnt
none). Log: ``experiments/output/rescored_curves.log``.
"""

from __future__ import annotations

import sys

import pandas as pd

from codesign.posthoc.rescore import curves_from_artefacts

from provenance import announce


def main(argv: list[str]) -> int:
    announce()
    root, names = argv[1], argv[2:]
    for name in names:
        added = curves_from_artefacts(root, name)
        curves = pd.read_parquet(f"{root}/learning_curves.parquet")
        mine = curves[curves.controller == name]
        per = mine.groupby(["task"]).agg(runs=("trial", "nunique"), generations=("generation", "size"))
        print(f"{root} {name}: curves of {added} runs added; learning_curves.parquet holds {mine.trial.nunique()} "
              f"bodies of it:\n{per.to_string()}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))

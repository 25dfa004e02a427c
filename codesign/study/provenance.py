"""A results folder's provenance, ``meta.json``: what made it (versions, evaluator, storage), every
part of a study run in parts (started, finished, told, why it stopped, its numerical environment)
and every numerical environment that computed a trial.

A part is recorded before it computes anything (``stopped: running``) and rewritten when it ends.
A driver killed outright never replaces its own entry: the next run, holding the folder's lock,
marks it ``killed`` with what the journal kept of it. So every part is recorded.
"""

from __future__ import annotations

import logging
import platform
from datetime import datetime, timezone
from typing import Any, Callable

from codesign import __version__
from codesign.environment import environment_id, resume_note, worker_note
from codesign.results.folder import read_meta
from codesign.results.schema import ATTR_INTERRUPTED
from codesign.results.store import ResultStore
from codesign.study.evaluators import Evaluator
from codesign.study.spec import StudySpec
from codesign.study.storage import masked_url

__all__ = ["Provenance"]

logger = logging.getLogger("codesign.study.driver")  # the driver's log: its records keep their logger name


class Provenance:
    """``meta.json`` of one run of the driver on ``spec``'s folder.

    Args:
      spec, evaluator: the study and what scores it.
      environment: the driver's numerical environment (:func:`codesign.environment.numerical_environment`).
      note: says a line to the user (stderr).
    """

    def __init__(self, spec: StudySpec, evaluator: Evaluator, environment: dict[str, Any],
                 note: Callable[[str], None]) -> None:
        self.spec = spec
        self.evaluator = evaluator
        self.environment = environment
        self.note = note
        #: Every numerical environment this run has seen, by id: the driver's and its workers'.
        self.environments: dict[str, dict[str, Any]] = {environment_id(environment): environment}
        self.run_index: int | None = None  # this part's entry in meta.json's runs
        self.store: ResultStore | None = None
        self.study: Any = None

    def attach(self, store: ResultStore, study: Any) -> None:
        """Where meta.json is written, and the study whose journal says what a killed part did."""
        self.store, self.study = store, study

    def check_environment(self) -> None:
        """Say when this part computes in another numerical environment than the study's last part:
        the same seeds then need not give the same scores, though the protocol is the same."""
        text = resume_note(read_meta(self.spec.output_dir).get("runs") or [], self.environment)
        if text:
            text = f"{self.spec.output_dir}: {text}"
            logger.info("%s", text)
            self.note(text)

    def worker_environment(self, outcome: Any) -> str | None:
        """The id of the numerical environment that computed ``outcome`` (None: not reported). The
        first outcome from an environment other than the driver's is said once, in one line: a
        cluster of unlike nodes gives scores that the same seeds need not repeat on another node."""
        if outcome.environment is None:
            return None
        key, record = outcome.environment
        if key not in self.environments:
            self.environments[key] = record
            text = worker_note(outcome.number, outcome.worker, self.environment, key, record)
            logger.info("%s", text)
            self.note(text)
            self.write(None)
        return key

    def write(self, run: dict[str, Any] | None) -> None:
        """Rewrite meta.json, with this part's entry ``run`` when given."""
        import optuna

        meta = read_meta(self.spec.output_dir)
        now = datetime.now(timezone.utc).isoformat(timespec="seconds")
        meta.setdefault("created", now)
        meta.update({
            "updated": now, "study_name": self.spec.name, "spec_hash": self.spec.design_hash(),
            "codesign_version": __version__, "optuna_version": optuna.__version__, "python": platform.python_version(),
            "evaluator": self.evaluator.describe(), "storage": masked_url(self.spec.storage),
            "evaluation_draw": self.spec.evaluation.draw,
        })
        meta["environments"] = {**(meta.get("environments") or {}), **self.environments}
        if run is not None:
            runs = meta.setdefault("runs", [])
            if self.run_index is None:
                for entry in runs:
                    if isinstance(entry, dict) and entry.get("stopped") == "running":
                        entry.update(self._killed_run(entry))
                runs.append(run)
                self.run_index = len(runs) - 1
            else:
                runs[self.run_index] = run
        self.store.write_meta(meta)

    def _killed_run(self, entry: dict[str, Any]) -> dict[str, Any]:
        """What the journal says of a part whose driver died without recording its end."""
        try:
            since = datetime.fromisoformat(str(entry.get("started")))
        except ValueError:
            return {"stopped": "killed"}
        # The trials a part told: not those its own recovery failed for the part before it.
        told = [t.datetime_complete for t in self.study.get_trials(deepcopy=False)
                if t.datetime_complete is not None and t.datetime_complete.astimezone(timezone.utc) >= since
                and not t.user_attrs.get(ATTR_INTERRUPTED)]
        last = max(told).astimezone(timezone.utc) if told else None
        return {"stopped": "killed", "told": len(told),
                "finished": last.isoformat(timespec="seconds") if last else None,
                "wall_seconds": round((last - since).total_seconds(), 3) if last else None,
                "note": "the driver stopped without recording its end (SIGKILL or the machine went down); "
                        "finished is the last trial the journal kept, told counts trials told from its start"}

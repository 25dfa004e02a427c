"""Simulation after a study: everything that runs bodies of a finished (or running) study again.

- :mod:`~codesign.posthoc.rescore`: another controller's rows for a study's bodies (``codesign rescore``);
- :mod:`~codesign.posthoc.episodes`: the saved policies replayed on their own held-out episodes,
  one row per episode (``episodes.parquet``, ``codesign episodes``);
- :mod:`~codesign.posthoc.audit`: a panel retrained at a larger budget beside the planner reference
  (``codesign audit``);
- :mod:`~codesign.posthoc.calibration`: a controller against ``planner-full`` on the audit's panel
  (``codesign calibrate``);
- :mod:`~codesign.posthoc.render`: a trial's stored policy rendered as a video (``codesign render DIR``).

This layer sits above :mod:`codesign.study` (it reads specs, seeds and folder locks) and below
:mod:`codesign.analysis`, whose reports show what it wrote.
"""

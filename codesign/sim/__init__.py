"""MuJoCo Argus models, the paper's tasks, metrics and batched closed-loop evaluation.

``codesign.sim.tasks`` and ``codesign.sim.config`` import without MuJoCo; the rest needs it.
"""

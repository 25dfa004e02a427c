"""MuJoCo Argus models, the paper's tasks, metrics and batched closed-loop evaluation.

``codesign.sim.model_isotropy`` gives the dynamic isotropy of any MuJoCo model (MJCF, .mjb or an
``MjModel``). ``codesign.sim.tasks`` and ``codesign.sim.config`` import without MuJoCo; the rest needs it.
"""

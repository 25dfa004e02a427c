# Optimisation space: any even leg count from 6 to 40, symmetric or perturbed Thomson layouts
# or squashed Fibonacci ones. Much of it is poorly isotropic or has touching feet, which the
# surrogate prunes before any simulation; repeated symmetric layouts are pruned as duplicates.
description: symmetric, perturbed and squashed layouts with 6 to 40 legs
leg_counts: {low: 6, high: 40, step: 2}
families:
  - type: thomson
  - type: perturbed
    base: thomson
    scale_rad: {low: 0.01, high: 1.0, log: true}
  - type: squashed
    base: fibonacci
    factor: [0.3, 1.0]

# A small space for the quick study: Thomson layouts of 12 and 20 legs with angular noise, so
# that some candidates fall below the study's isotropy floor (pruned) and some feet collide.
description: perturbed Thomson layouts with 12 or 20 legs
leg_counts: [12, 20]
families:
  - type: perturbed
    base: thomson
    scale_rad: [0.0, 0.25]

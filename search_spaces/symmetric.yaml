# The 18 symmetric variants of the paper (Fig. 3B, 4): Thomson layouts with 6 to 40 legs.
description: Thomson layouts, 6 to 40 legs in steps of 2
leg_counts: {low: 6, high: 40, step: 2}
families:
  - type: thomson

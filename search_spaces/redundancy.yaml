# Redundancy study (paper, Fig. S3): morphologies at 12, 20 and 32 legs spanning isotropy from
# about 0.25 to each leg count's symmetric maximum, with no two feet touching when retracted.
#
# Uniform random directions are too isotropic at 32 legs and almost never keep the feet apart
# (16.6 deg), so three families share the work (measured with `codesign.isotropy`, see
# docs/study-spec.md): perturbed Thomson layouts cover the top of the range, squashed
# Fibonacci layouts the middle, and Fibonacci layouts compressed into an equatorial band the
# bottom (eta ~ 0.78 x height); quotas in the study spec keep every isotropy bin even.
description: perturbed, squashed and banded layouts at 12, 20 and 32 legs for even isotropy coverage
leg_counts: [12, 20, 32]
families:
  - type: perturbed
    base: thomson
    scale_rad: {low: 0.005, high: 0.6, log: true}
  - type: squashed
    base: fibonacci
    factor: [0.2, 1.0]
    scale_rad: [0.0, 0.1]
  - type: band
    base: fibonacci
    height: [0.28, 0.95]
    scale_rad: [0.0, 0.03]
constraints:
  min_leg_angle_deg: 16.6   # retracted Argus feet (radius 0.06 m, centres 0.415 m out) touch below 16.6 deg

"""The README's train-prior command with the leg-odometry velocity estimate (needs policy.diff applied)."""
import functools, sys
import codesign.control.training as training
from codesign.control.policy import FeatureMap
training.FeatureMap = functools.partial(FeatureMap, velocity="odometry")
from codesign.cli.main import main
sys.exit(main(["train-prior", "--bodies", "48", "--val-bodies", "6", "--thomson", "6-40:2", "--generations", "150",
               "--layouts-per-generation", "4", "--seed", "0", "--sigma0", "0.3", "--train", "population=12",
               "--train", "val_every=5", "-o", "/tmp/prior_odom.npz", "--curve", "/tmp/prior_odom_curve.parquet"]))

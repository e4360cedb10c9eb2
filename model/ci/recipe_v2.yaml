# The CI dataset for motion (issue 14): the retraining of 2026-12-15 ran on it (model/ci/README.md).
#   simvo generate --recipe model/ci/recipe_v2.yaml --out data/ci_v2 --jobs 2
# Three quarters of the training flights are low stop-and-go motion flights among the obstacles
# (flights/ci_motion.yaml: 2-6 m up, hovers, yaw in place, climbs, descents, forward/backward/
# sideways and turning legs, 0-5 m/s), where the closed-loop missions fly and the image moves most
# (measured at 128 px: median 0.76 px of flow per frame pair, 0.41 px of it from translation, p90
# 1.9 px); a quarter are the CI explorations above them
# (flights/ci_explore.yaml, 13-17 m, 2-4.5 m/s forward, sub-pixel translational flow), so the
# high missions are not out of the training distribution. 128 px, with depth so that
# `simvo stats --data data/ci_v2 --flow-only` measures the optical flow the network must read.
# Seeds: ci_motion 1100.., ci_explore 100.. (the v1 recipe's explorations); no split shares a seed.
# Flights recorded in closed loop join the training data through `simvo dagger` (model/ci/README.md,
# "Retraining for motion"), which mixes every round's recordings with train and train_high.
name: ci_small_v2
scene: ci_small
resolution_px: 128
views: [color_left, depth]
splits:
  train:
    flights: [ci_motion]
    seeds: [1100, 1101, 1102, 1103, 1104, 1105, 1106, 1107, 1108, 1109, 1110, 1111]
    climates: [sunny, cloudy]
  train_high:
    flights: [ci_explore]
    seeds: [100, 101, 102, 103]
    climates: [sunny, cloudy]
  val:
    flights: [ci_motion, ci_explore]
    seeds: [1200, 1201, 200, 201]
    climates: [sunny, cloudy]
  test:
    flights: [ci_motion, ci_explore]
    seeds: [1300, 1301, 300, 301]
    climates: [sunny, cloudy]

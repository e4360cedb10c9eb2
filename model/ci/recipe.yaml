# The CI dataset (issue: CI regression on small scenes). One command regenerates it:
#   simvo generate --recipe model/ci/recipe.yaml --out data/ci
# writing data/ci/<split>/ci_small/<climate>/... Every flight is a seeded random exploration of
# scenes/ci_small (flights/ci_explore.yaml); the seeds below fix the paths, so the same recipe
# gives the same files. Train, validation and test flights never share a seed.
name: ci_small_v1
scene: ci_small
resolution_px: 128
views: [color_left]
splits:
  train:
    flights: [ci_explore]
    seeds: [100, 101, 102, 103, 104, 105]
    climates: [sunny, cloudy]
  val:
    flights: [ci_explore]
    seeds: [200, 201]
    climates: [sunny, cloudy]
  test:
    flights: [ci_explore]
    seeds: [300, 301]
    climates: [sunny, cloudy]

# A three-candidate grid for tests and quick checks: the default plus two seeded draws.
axes:
  min_gap: [0.5, 2.5]
  accel_max: [1.0, 2.5]
  target_speed_scale: [0.8, 1.15]
sample: 2
seed: 0

# A broad distribution of training references: random minimum-jerk paths through waypoints
# and slaloms, each optionally carrying a smooth random perturbation of the setpoint like the one
# a correction applies (so the data covers corrected flight). Every flight draws from `seed`.
name: random
kind: random
flights_per_task: 4
seed: 11
box: {north: [-6.0, 10.0], east: [-6.0, 6.0], down: [-3.0, -1.0]}   # m, waypoints stay inside
waypoints: [2, 5]            # number of waypoints after the start
segment_length: [1.0, 4.0]   # m
average_speed: [0.3, 1.2]    # m/s (min-jerk peaks at 1.9 times the average)
slalom_probability: 0.35     # the rest are random waypoint paths
slalom: {length: [5.0, 10.0], amplitude: [0.2, 0.8], gates: [3, 6]}
perturbation:
  probability: 0.6
  amplitude_m: [0.02, 0.3]   # horizontal, per axis; vertical gets a third
  frequency_hz: [0.05, 0.6]
hold_s: 1.0

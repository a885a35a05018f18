# Gains chosen by `companion tune` on the tuning set (training missions and faults only;
# no test scenario is flown). Each (FC profile, variant) flew every grid point on every
# tuning flight; the lowest mean average path deviation won. Regenerate, do not edit.
provenance:
  tuning_set: params/eval/tuning.yaml
  flights: 8
  grid_points: 48
gains:
  pd:
    paper: {kp: 0.5, ki: 0.1, kd: 0.0}   # 8.87 cm on the tuning set (defaults 12.78), tuned 2026-12-15
    no_predictor: {kp: 1.0, ki: 0.1, kd: 0.5}   # 4.63 cm on the tuning set (defaults 4.63)
    no_meta: {kp: 0.5, ki: 0.1, kd: 0.25}   # 6.09 cm on the tuning set (defaults 7.01), tuned 2026-12-15
    no_relearn: {kp: 0.5, ki: 0.1, kd: 0.0}   # 7.93 cm on the tuning set (defaults 8.56)
    oracle_paper: {kp: 2.0, ki: 0.1, kd: 0.5}   # 4.03 cm on the tuning set (defaults 4.19)
    oracle_best: {kp: 0.5, ki: 0.1, kd: 0.0}   # 0.82 cm on the tuning set (defaults 0.82)
    best: {kp: 0.5, ki: 0.1, kd: 0.0}   # 0.90 cm on the tuning set (defaults 0.91), tuned 2026-12-17
    no_predictor@mocap: {kp: 1.0, ki: 0.1, kd: 0.5}   # 4.56 cm on the tuning set (defaults 4.56), tuned 2026-12-17
    no_predictor@vision: {kp: 1.0, ki: 0.1, kd: 0.5}   # 5.07 cm on the tuning set (defaults 5.07), tuned 2026-12-17
    best@mocap: {kp: 0.5, ki: 0.1, kd: 0.0}   # 0.93 cm on the tuning set (defaults 0.93), tuned 2026-12-17
    best@vision: {kp: 0.5, ki: 0.1, kd: 0.25}   # 2.02 cm on the tuning set (defaults 2.05), tuned 2026-12-17
    best@mocap@50ms: {kp: 3.0, ki: 0.1, kd: 0.5}   # 1.37 cm on the tuning set (defaults 1.40), tuned 2026-12-17
    no_predictor@mocap@50ms: {kp: 1.0, ki: 0.1, kd: 0.5}   # 5.42 cm on the tuning set (defaults 5.42), tuned 2026-12-17
    best@vision@50ms: {kp: 0.5, ki: 0.1, kd: 0.0}   # 2.71 cm on the tuning set (defaults 2.76), tuned 2026-12-17
    no_predictor@vision@50ms: {kp: 1.0, ki: 0.1, kd: 0.5}   # 6.00 cm on the tuning set (defaults 6.00), tuned 2026-12-17
    best@px4-sih: {kp: 0.5, ki: 0.1, kd: 0.0}   # 7.00 cm on the tuning set (defaults 7.04), tuned 2026-12-18
    no_predictor@px4-sih: {kp: 1.0, ki: 0.1, kd: 0.25}   # 8.92 cm on the tuning set (defaults 8.98), tuned 2026-12-18
    paper@px4-sih: {kp: 0.5, ki: 0.1, kd: 0.5}   # 14.62 cm on the tuning set (defaults 16.66), tuned 2026-12-18
  px4:
    paper: {kp: 2.0, ki: 0.1, kd: 0.25}   # 10.81 cm on the tuning set (defaults 11.99), tuned 2026-12-15
    no_predictor: {kp: 3.0, ki: 0.1, kd: 0.5}   # 7.61 cm on the tuning set (defaults 11.13)
    no_meta: {kp: 2.0, ki: 0.1, kd: 0.5}   # 11.24 cm on the tuning set (defaults 12.05), tuned 2026-12-15
    no_relearn: {kp: 2.0, ki: 0.1, kd: 0.0}   # 11.95 cm on the tuning set (defaults 13.45)
    oracle_paper: {kp: 3.0, ki: 0.5, kd: 0.5}   # 6.62 cm on the tuning set (defaults 10.38)
    oracle_best: {kp: 0.5, ki: 0.5, kd: 0.0}   # 2.65 cm on the tuning set (defaults 3.07)
    best: {kp: 3.0, ki: 0.5, kd: 0.5}   # 2.20 cm on the tuning set (defaults 3.35), tuned 2026-12-18
    no_predictor@mocap: {kp: 3.0, ki: 0.1, kd: 0.5}   # 7.54 cm on the tuning set (defaults 11.06), tuned 2026-12-17
    no_predictor@vision: {kp: 3.0, ki: 0.1, kd: 0.5}   # 7.86 cm on the tuning set (defaults 11.30), tuned 2026-12-17
    best@mocap: {kp: 3.0, ki: 0.5, kd: 0.5}   # 2.21 cm on the tuning set (defaults 3.32), tuned 2026-12-18
    best@vision: {kp: 3.0, ki: 0.5, kd: 0.5}   # 2.93 cm on the tuning set (defaults 3.88), tuned 2026-12-18
    best@mocap@50ms: {kp: 3.0, ki: 0.5, kd: 0.5}   # 2.81 cm on the tuning set (defaults 3.60), tuned 2026-12-18
    no_predictor@mocap@50ms: {kp: 3.0, ki: 0.1, kd: 0.5}   # 9.18 cm on the tuning set (defaults 11.82), tuned 2026-12-17
    best@vision@50ms: {kp: 3.0, ki: 0.5, kd: 0.5}   # 3.54 cm on the tuning set (defaults 4.13), tuned 2026-12-18
    no_predictor@vision@50ms: {kp: 3.0, ki: 0.1, kd: 0.5}   # 9.96 cm on the tuning set (defaults 12.45), tuned 2026-12-17
    best@px4-sih: {kp: 2.0, ki: 0.1, kd: 0.5}   # 8.39 cm on the tuning set (defaults 8.64), tuned 2026-12-18
    no_predictor@px4-sih: {kp: 2.0, ki: 0.1, kd: 0.5}   # 12.92 cm on the tuning set (defaults 15.00), tuned 2026-12-18
    paper@px4-sih: {kp: 2.0, ki: 0.1, kd: 0.25}   # 16.14 cm on the tuning set (defaults 17.13), tuned 2026-12-18

# The paper's experiment-style mission (section VI): a 5 m minimum-jerk line at 0.4 m/s on average.
name: line-0.4
frame: ned
takeoff_altitude_m: 1.0
start: [0.0, 0.0, -1.0]
segments:
  - {to: [5.0, 0.0, -1.0], duration_s: 12.5}   # 0.4 m/s on average (the paper's speeds are averages)
end_action: land

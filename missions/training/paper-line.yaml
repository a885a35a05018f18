# The paper's experiment-style training references (section VI): one straight minimum-jerk line
# flown at three average speeds. NED, metres, m/s.
name: paper-line
kind: line
start: [0.0, 0.0, -1.0]
end: [5.0, 0.0, -1.0]
average_speeds: [0.25, 0.35, 0.45]
hold_s: 1.0

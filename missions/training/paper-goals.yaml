# The paper's training references (section V): minimum-jerk trajectories to four goals with
# several initial and final speeds, flown from hover at the start. NED, metres, m/s.
name: paper-goals
kind: goals
start: [0.0, 0.0, -1.0]
goals:
  - [4.0, 0.0, -1.0]
  - [3.0, 3.0, -1.0]
  - [0.0, -4.0, -1.5]
  - [-3.0, 2.0, -1.0]
initial_speeds: [0.0, 0.3, 0.6]    # m/s along the direction to the goal
final_speeds: [0.0, 0.3, 0.6]      # m/s
average_speed: 0.8                 # m/s: duration = distance / average speed
hold_s: 1.0                        # s flown at the goal after the trajectory ends

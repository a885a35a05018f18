# The paper's simulation mission (section V): from [0, 0, 1] to [8, 0, 1] m (z up there; NED here),
# a minimum-jerk slalom between obstacles, 10 s.
name: paper-slalom
description: "Yel & Bezzo, Fig. 3 and 4: slalom between obstacles to a goal 8 m ahead"
frame: ned
takeoff_altitude_m: 1.0
start: [0.0, 0.0, -1.0]
segments:
  - {to: [2.0, 0.5, -1.0], duration_s: 2.5}
  - {to: [4.0, -0.5, -1.0], duration_s: 2.5}
  - {to: [6.0, 0.5, -1.0], duration_s: 2.5}
  - {to: [8.0, 0.0, -1.0], duration_s: 2.5}
obstacles:
  - {center: [2.0, -0.35], radius_m: 0.25}
  - {center: [4.0, 0.35], radius_m: 0.25}
  - {center: [6.0, -0.35], radius_m: 0.25}
end_action: land

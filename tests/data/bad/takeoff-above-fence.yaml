# A take-off to 119.5 m: under 120 m, but inside the 1.5 m margin the fence check keeps.
name: takeoff-above-fence
takeoff_altitude_m: 119.5
start: [0, 0, -2]
segments:
  - {to: [2, 0, -2], speed_m_s: 1.0}

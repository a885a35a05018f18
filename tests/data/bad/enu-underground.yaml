# frame enu: (east, north, up); an up of -1 is 1 m below home.
name: enu-underground
frame: enu
start: [0, 0, 1]
segments:
  - {to: [0, 2, -1], speed_m_s: 0.5}

name: gusts
description: "2 m/s wind from the west (blowing east) with 1 m/s RMS gusts"
faults:
  - kind: wind
    east_m_s: 2.0
    gust_m_s: 1.0
    gust_period_s: 4.0
    seed: 7

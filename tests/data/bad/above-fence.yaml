# 150 m above home: over the SITL's fence ceiling GF_MAX_VER_DIST 120 m.
name: above-fence
start: [0, 0, -2]
segments:
  - {to: [0, 5, -150], duration_s: 200}

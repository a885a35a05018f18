# Ground commands on {prefix}/v1/{id}/cmd (companion/ground/commands.py, docs/ground.md): what a
# command must be to be obeyed. SI units; times are Unix time in seconds.
commands:
  max_age_s: 5.0            # a command whose `t` is older than this is stale: refused
  clock_skew_s: 1.0         # allowed between the ground's clock and the companion's, either way
  max_payload_bytes: 4096   # the raw payload, checked before anything is decoded
  max_depth: 4              # JSON nesting: a command is one flat object (or the signed envelope)

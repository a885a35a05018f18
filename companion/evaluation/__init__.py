"""The evaluator: closed-loop runs in the SITL batch mode, tuning, the table and figures."""

"""The ground link: MQTT state, events and commands (off unless configured)."""

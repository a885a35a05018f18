"""The flight process: the FC link (MAVSDK), the control loop and its watchdog, flight logs."""

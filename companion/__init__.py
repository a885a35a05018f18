"""The companion: keeps a damaged quadrotor on its path by correcting the setpoints it streams.

Core modules (trajectory, learning.features, learning.model, learning.pruning) are pure numpy and
scikit-learn: no asyncio, no MAVSDK, no torch. The offline stage (learning.dataset, learning.maml)
may import `sitl` and torch; the flight path never does.
"""

__version__ = "0.1.0"

"""The MAVLink 2 server: PX4 SITL conventions on an asyncio UDP endpoint, pymavlink as codec."""

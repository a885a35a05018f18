# The SITL, the companion and a broker: the companion flies the paper's slalom under F1* over
# MAVLink and exits with its result; `docker/run-compose.sh` runs it to a pass or fail exit code.
name: meta-tracking
services:
  mosquitto:
    image: localhost/meta-tracking-mosquitto:latest
  sitl:
    image: localhost/meta-tracking-sitl:latest
    # --offboard-partner first: the companion dials in from its own container, so the offboard
    # link latches it as its partner (PX4's stock SITL link, without -t)
    command: ["run", "--speed", "2", "--fc", "px4", "--scenario", "params/scenarios/f1star.yaml",
              "--offboard-partner", "first", "--log-level", "WARNING"]
  companion:
    image: localhost/meta-tracking-companion:latest
    depends_on: [sitl, mosquitto]
    # udpout: the companion writes first and the SITL latches it as its partner (as PX4 does)
    command: ["fly", "missions/paper-slalom.yaml", "--url", "udpout://sitl:14580",
              "--time-scale", "2", "--method", "best", "--mqtt", "mosquitto:1883",
              "--vehicle", "compose", "--fault", "F1star", "--log", "/tmp/logs"]

# The SITL, the companion and a broker: the companion flies the paper's slalom under F1* over
# MAVLink and exits with its result; `docker/run-compose.sh` runs it to a pass or fail exit code.
name: meta-tracking
services:
  mosquitto:
    image: localhost/meta-tracking-mosquitto:latest
    # example passwords for this self-contained scenario: set the two variables for anything
    # else (the ACL lets `compose` write only its own topics, `ground` command any vehicle)
    environment:
      MQTT_USERS: "compose=${MQTT_COMPANION_PASSWORD:-compose-example} ground=${MQTT_GROUND_PASSWORD:-ground-example}"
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
              "--speed", "2", "--method", "best", "--mqtt", "mosquitto:1883",
              "--vehicle", "compose", "--mqtt-user", "compose", "--mqtt-password-env",
              "MQTT_PASSWORD", "--fault-label", "F1star", "--log", "/tmp/logs"]
    environment:
      MQTT_PASSWORD: "${MQTT_COMPANION_PASSWORD:-compose-example}"

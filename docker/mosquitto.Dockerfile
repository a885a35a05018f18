# An MQTT broker for the ground link: Debian's mosquitto on 1883, passwords and a per-vehicle
# ACL (docker/mosquitto/: the configuration to copy; MQTT_USERS gives the passwords at start).
ARG DEBIAN=localhost/debian:bookworm
FROM ${DEBIAN}
RUN apt-get update \
    && apt-get install -y --no-install-recommends mosquitto=2.* \
    && rm -rf /var/lib/apt/lists/* \
    && mkdir -p /mosquitto /etc/mosquitto/meta-tracking \
    && chown mosquitto /mosquitto
COPY docker/mosquitto/mosquitto.conf docker/mosquitto/acl /etc/mosquitto/meta-tracking/
COPY docker/mosquitto/entrypoint.sh /usr/local/bin/mosquitto-entrypoint
EXPOSE 1883
USER mosquitto
ENTRYPOINT ["/usr/local/bin/mosquitto-entrypoint"]

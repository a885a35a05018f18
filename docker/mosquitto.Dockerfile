# An MQTT broker for the ground link: Debian's mosquitto, anonymous, on 1883.
ARG DEBIAN=localhost/debian:bookworm
FROM ${DEBIAN}
RUN apt-get update \
    && apt-get install -y --no-install-recommends mosquitto=2.* \
    && rm -rf /var/lib/apt/lists/* \
    && printf 'listener 1883 0.0.0.0\nallow_anonymous true\npersistence false\n' > /etc/mosquitto/compose.conf
EXPOSE 1883
USER mosquitto
ENTRYPOINT ["mosquitto", "-c", "/etc/mosquitto/compose.conf"]

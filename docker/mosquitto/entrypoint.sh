#!/bin/sh
# Make the broker's password file from MQTT_USERS ("user=password user=password ..."), then
# run mosquitto. Paths can be moved (the test suite runs this same script on loopback).
set -eu
PASSWD=${MOSQUITTO_PASSWD:-/mosquitto/passwd}
CONF=${MOSQUITTO_CONF:-/etc/mosquitto/meta-tracking/mosquitto.conf}
: "${MQTT_USERS:?set MQTT_USERS to user=password pairs}"
: > "$PASSWD"
chmod 600 "$PASSWD"
for pair in $MQTT_USERS; do
  user=${pair%%=*}
  password=${pair#*=}
  if [ -z "$user" ] || [ "$user" = "$pair" ] || [ -z "$password" ]; then
    echo "entrypoint: MQTT_USERS entry '$user' is not user=password" >&2
    exit 2
  fi
  mosquitto_passwd -b "$PASSWD" "$user" "$password"
done
exec mosquitto -c "$CONF"

# The Python base the project's images build on: Debian bookworm's Python 3.11 in a venv.
# Where a registry is reachable, python:3.11-slim serves as well (docker/README.md).
ARG DEBIAN=localhost/debian:bookworm
FROM ${DEBIAN}
RUN apt-get update \
    && apt-get install -y --no-install-recommends python3=3.11.* python3-venv=3.11.* ca-certificates=* \
    && rm -rf /var/lib/apt/lists/* \
    && python3 -m venv /opt/venv
ENV PATH=/opt/venv/bin:$PATH PYTHONUNBUFFERED=1

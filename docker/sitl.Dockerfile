# The SITL: an emulated PX4 autopilot with injectable faults, MAVLink 2 over UDP.
ARG BASE=python:3.11-slim
FROM ${BASE}
WORKDIR /app
COPY docker/requirements-sitl.txt /app/docker/requirements.txt
# the wheels mounted for the install only: copied in, they would stay in a layer of the image
RUN --mount=type=bind,source=docker/wheels,target=/wheels \
    pip install --no-cache-dir --no-index --find-links /wheels -r /app/docker/requirements.txt
COPY mtcommon /app/mtcommon
COPY sitl /app/sitl
COPY params /app/params
ENV PYTHONPATH=/app NUMBA_CACHE_DIR=/tmp/numba
# compile the physics kernels now, not at every start
RUN python -c "from sitl.batch import make_engine; make_engine([[]]).warm_up()"
EXPOSE 14580/udp 18570/udp
HEALTHCHECK --interval=2s --timeout=5s --retries=15 CMD ["python", "-m", "sitl.health"]
ENTRYPOINT ["python", "-m", "sitl"]
CMD ["run", "--scenario", "params/scenarios/f1star.yaml"]

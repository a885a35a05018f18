# The companion: flies a mission on a PX4-compatible flight controller (no torch in here).
ARG BASE=python:3.11-slim
FROM ${BASE}
WORKDIR /app
COPY docker/wheels /wheels
COPY docker/requirements.txt /app/docker/requirements.txt
RUN pip install --no-cache-dir --no-index --find-links /wheels -r /app/docker/requirements.txt \
    && rm -rf /wheels
COPY companion /app/companion
# The shared YAML reader and data locator (mtcommon); the flight path still imports sitl's fault
# names and layout (sitl.faults, sitl.layout: numpy and PyYAML only).
COPY mtcommon /app/mtcommon
COPY sitl /app/sitl
COPY params /app/params
COPY missions /app/missions
ENV PYTHONPATH=/app NUMBA_CACHE_DIR=/tmp/numba MPLCONFIGDIR=/tmp/matplotlib
RUN python -c "from companion.trajectory import through; import numpy as np; \
    through(np.array([[0, 0, -1], [1, 0, -1.0]]), speeds=1.0).closest(np.zeros(3), 0.0, 1.0)"
ENTRYPOINT ["python", "-m", "companion"]
CMD ["fly", "missions/paper-slalom.yaml"]

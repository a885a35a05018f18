# The companion: flies a mission on a PX4-compatible flight controller (no torch in here).
ARG BASE=python:3.11-slim
FROM ${BASE}
WORKDIR /app
COPY docker/requirements-companion.txt /app/docker/requirements.txt
# the wheels mounted for the install only: copied in, they would stay in a layer of the image
RUN --mount=type=bind,source=docker/wheels,target=/wheels \
    pip install --no-cache-dir --no-index --find-links /wheels -r /app/docker/requirements.txt
COPY companion /app/companion
# the shared YAML reader and data locator; not sitl/: the flight imports none of it
# (tests/test_layers.py)
COPY mtcommon /app/mtcommon
COPY params /app/params
COPY missions /app/missions
ENV PYTHONPATH=/app NUMBA_CACHE_DIR=/tmp/numba
RUN python -c "from companion.trajectory import through; import numpy as np; \
    through(np.array([[0, 0, -1], [1, 0, -1.0]]), speeds=1.0).closest(np.zeros(3), 0.0, 1.0)"
ENTRYPOINT ["python", "-m", "companion"]
CMD ["fly", "missions/paper-slalom.yaml"]

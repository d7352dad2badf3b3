# One image for the agv-nav services: `docker run agv-nav:0.1.0 planner --connect tcp/router:7447`.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    NO_COLOR=1 \
    NUMBA_CACHE_DIR=/tmp/numba-cache

WORKDIR /app
COPY pyproject.toml README.md ./
COPY messages ./messages
COPY services ./services
COPY sim ./sim
RUN pip install . \
    && useradd --create-home --uid 10001 agv \
    && mkdir -p /recordings \
    && chown agv /recordings

USER agv
VOLUME ["/recordings"]
# SIGTERM (docker stop) is handled by every service: it closes its session and, for the
# simulator, finishes the recording. Compose also runs an init process (init: true).
ENTRYPOINT ["agv-nav"]
CMD ["--help"]

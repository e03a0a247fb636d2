# omnituner dashboard: docker build -t omnituner . && docker run -p 8080:8080 omnituner
FROM python:3.11.11-slim-bookworm

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

WORKDIR /app
COPY constraints.txt pyproject.toml README.md ./
COPY sim ./sim
COPY app ./app
COPY static ./static
# PIP_CONSTRAINT pins the build backend too (pip passes it to the isolated build).
RUN PIP_CONSTRAINT=/app/constraints.txt pip install --no-cache-dir /app \
    && groupadd --gid 10001 omnituner \
    && useradd --create-home --uid 10001 --gid 10001 omnituner \
    && mkdir -p /data/presets \
    && chown omnituner:omnituner /data/presets

ENV OMNITUNER_HOST=0.0.0.0 \
    OMNITUNER_PORT=8080 \
    OMNITUNER_PRESETS=/data/presets
VOLUME ["/data/presets"]
EXPOSE 8080
USER 10001:10001
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
    CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen('http://127.0.0.1:' + os.environ.get('OMNITUNER_PORT', '8080') + '/', timeout=4)"]
# exec form: the server is PID 1 and handles SIGTERM itself (stops in well under 5 s)
CMD ["omnituner", "serve"]

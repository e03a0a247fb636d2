# omnituner dashboard: docker build -t omnituner . && docker run -p 8080:8080 omnituner
# (prints the URL with its token; or docker run -e OMNITUNER_TOKEN=... to choose one).
# Read-only root: docker run --read-only --tmpfs /tmp -p 8080:8080 -v presets:/data/presets omnituner
FROM python:3.11.11-slim-bookworm@sha256:081075da77b2b55c23c088251026fb69a7b2bf92471e491ff5fd75c192fd38e5

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

# tini as PID 1: it forwards SIGTERM to the server and reaps the job processes' orphans
RUN apt-get update \
    && apt-get install -y --no-install-recommends tini=0.19.0-1+b3 \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /app
# Dependencies first, from pyproject.toml's list at the pinned versions: this layer is
# rebuilt only when those two files change, not on every edit of the source.
COPY constraints.txt pyproject.toml ./
RUN python -c "import tomllib; print('\n'.join(tomllib.load(open('pyproject.toml', 'rb'))['project']['dependencies']))" > /tmp/requirements.txt \
    && pip install --no-cache-dir -c /app/constraints.txt -r /tmp/requirements.txt hatchling \
    && rm /tmp/requirements.txt

COPY README.md ./
COPY sim ./sim
COPY app ./app
COPY static ./static
# The source alone, without dependencies (all installed above) or a build download.
RUN pip install --no-cache-dir --no-deps --no-build-isolation /app

RUN groupadd --gid 10001 omnituner \
    && useradd --create-home --uid 10001 --gid 10001 omnituner \
    && mkdir -p /data/presets \
    && chown omnituner:omnituner /data/presets

# MPLCONFIGDIR: python-control imports matplotlib, which needs a writable cache folder
# (/tmp: a tmpfs under --read-only). No token here: serve generates one and prints it.
ENV OMNITUNER_HOST=0.0.0.0 \
    OMNITUNER_PORT=8080 \
    OMNITUNER_PRESETS=/data/presets \
    MPLCONFIGDIR=/tmp/matplotlib
VOLUME ["/data/presets"]
EXPOSE 8080
USER 10001:10001
# /healthz: a 3-byte answer from the gate, no token needed (it tells nothing but "up")
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
    CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen('http://127.0.0.1:' + os.environ.get('OMNITUNER_PORT', '8080') + '/healthz', timeout=4)"]
ENTRYPOINT ["/usr/bin/tini", "--"]
# beyond loopback (0.0.0.0) serve requires a token: $OMNITUNER_TOKEN, else a generated one
CMD ["omnituner", "serve"]

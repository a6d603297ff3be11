# One image for the API and the worker (docker-compose.yml runs it with two commands).
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    NUMBA_CACHE_DIR=/var/cache/numba \
    MOTIONSTYLE_VAR_DIR=/var/lib/motionstyle

RUN apt-get update \
    && apt-get install -y --no-install-recommends nodejs npm curl \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /srv/motionstyle
COPY pyproject.toml README.md ./
COPY app ./app
COPY worker ./worker
COPY migrations ./migrations
COPY frontend ./frontend
RUN pip install --no-cache-dir . \
    && cd frontend && npm ci --no-audit --no-fund --loglevel=error \
    && mkdir -p /var/cache/numba /var/lib/motionstyle

EXPOSE 8000
CMD ["motionstyle", "serve"]

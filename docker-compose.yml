# Deployment: PostgreSQL, the API, and two worker replicas built from the one Dockerfile.
# The API and the workers read the database URL from MOTIONSTYLE_DATABASE_URL.
services:
  db:
    image: postgres:15
    environment:
      POSTGRES_USER: motionstyle
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:-motionstyle}
      POSTGRES_DB: motionstyle
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U motionstyle -d motionstyle"]
      interval: 5s
      timeout: 3s
      retries: 20

  api:
    build: .
    command: ["motionstyle", "serve"]
    environment:
      MOTIONSTYLE_DATABASE_URL: postgresql+psycopg://motionstyle:${POSTGRES_PASSWORD:-motionstyle}@db:5432/motionstyle
      MOTIONSTYLE_ENVIRONMENT: production
      MOTIONSTYLE_SECRET_KEY: ${MOTIONSTYLE_SECRET_KEY:?set MOTIONSTYLE_SECRET_KEY to a random value of 32+ characters}
      MOTIONSTYLE_HOST: 0.0.0.0
      MOTIONSTYLE_PORT: "8000"
      MOTIONSTYLE_IN_PROCESS_WORKER: "false"
      MOTIONSTYLE_API_PROCESSES: "2"  # one web server process per core
    ports:
      - "127.0.0.1:8000:8000"
    depends_on:
      db:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "curl", "-fsS", "http://127.0.0.1:8000/readyz"]
      interval: 10s
      timeout: 3s
      retries: 10

  worker:
    build: .
    command: ["motionstyle", "worker", "--concurrency", "2"]
    environment:
      MOTIONSTYLE_DATABASE_URL: postgresql+psycopg://motionstyle:${POSTGRES_PASSWORD:-motionstyle}@db:5432/motionstyle
      MOTIONSTYLE_ENVIRONMENT: production
      MOTIONSTYLE_SECRET_KEY: ${MOTIONSTYLE_SECRET_KEY:?set MOTIONSTYLE_SECRET_KEY to a random value of 32+ characters}
    depends_on:
      db:
        condition: service_healthy
      api:
        condition: service_healthy
    deploy:
      replicas: 2
    stop_grace_period: 60s
    healthcheck:
      test: ["CMD", "motionstyle", "worker", "--check"]
      interval: 30s
      timeout: 10s
      retries: 3

volumes:
  pgdata:

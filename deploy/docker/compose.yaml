# powerflex on one Docker host: a Fast DDS discovery server, a coordinator that trains one job,
# N workers and a controller that drives the cycle with the trained models.
#
#   docker compose -f deploy/docker/compose.yaml up --build --scale worker=4
#
# Every process discovers the others through the discovery server (the entrypoint renders the
# client profile for POWERFLEX_DISCOVERY_SERVER, see deploy/docker/entrypoint.sh). Workers take
# their id from the container hostname, so --scale needs no per-replica settings. The job
# directory (checkpoints steps/phi_<k>.json, fits.csv, reach.csv, model_set.json,
# summary.json) and the controller's outputs are on the volume `powerflex-data`, mounted at
# /var/lib/powerflex. Job settings come from the environment (defaults below), e.g.
#   POWERFLEX_MODE=fixed POWERFLEX_JOB=udds-fixed docker compose ... up
# Run where this was written with Debian's podman-compose 1.0.3 and podman 4.3 (no Docker
# engine there): tests/container/container_test.sh starts it with two workers (podman-compose
# ignores --scale: an override file sets deploy.replicas) and checks the job's model_digest.
# Not run with Docker Compose itself; tests/deploy validates it with `docker-compose config`.

x-powerflex: &powerflex
  image: powerflex:${POWERFLEX_IMAGE_TAG:-0.1.0}
  environment:
    POWERFLEX_DISCOVERY_SERVER: discovery-server:11811
  depends_on:
    discovery-server:
      condition: service_healthy

services:
  discovery-server:
    image: powerflex:${POWERFLEX_IMAGE_TAG:-0.1.0}
    build:
      context: ../..
      dockerfile: deploy/docker/Dockerfile
    # Server id 0 is the GUID prefix the client profile names. SIGINT: SIGTERM leaves its
    # shared-memory files behind (shared/FASTDDS_NOTES.md).
    command: ["fast-discovery-server", "-i", "0", "-l", "0.0.0.0", "-p", "11811"]
    stop_signal: SIGINT
    restart: unless-stopped
    healthcheck:
      # Listening on UDP 11811 (0x2E23).
      test: ["CMD", "sh", "-c", "grep -qi ':2E23 ' /proc/net/udp"]
      interval: 5s
      timeout: 2s
      retries: 3

  coordinator:
    <<: *powerflex
    # Trains the job, writes the job directory, then serves the models to late joiners until
    # stopped (add --exit-when-done to only train).
    command:
      - powerflex-coordinator
      - --config
      - /usr/local/share/powerflex/configs/${POWERFLEX_CONFIG:-paper.toml}
      - --cycle
      - /usr/local/share/powerflex/data/${POWERFLEX_CYCLE:-cycle_udds.csv}
      - --from
      - "${POWERFLEX_FROM:-190}"
      - --to
      - "${POWERFLEX_TO:-250}"
      - --mode
      - ${POWERFLEX_MODE:-flexible}
      - --job
      - ${POWERFLEX_JOB:-udds-flexible}
      - --job-dir
      - /var/lib/powerflex/jobs/${POWERFLEX_JOB:-udds-flexible}
      - --domain
      - "${POWERFLEX_DOMAIN:-0}"
      - --prefix
      - ${POWERFLEX_PREFIX:-powerflex}
      - --health-file
      - /run/powerflex/health.json
    restart: on-failure
    volumes:
      - powerflex-data:/var/lib/powerflex
    healthcheck:
      test: ["CMD", "check-health", "/run/powerflex/health.json", "--max-age", "15"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 30s

  worker:
    <<: *powerflex
    # No container_name and no fixed id: the id is the hostname (POWERFLEX_WORKER_ID, set by
    # the entrypoint), unique per replica of `--scale worker=N`.
    command:
      - sh
      - -c
      - >-
        exec powerflex-worker --id "$$POWERFLEX_WORKER_ID"
        --threads "${POWERFLEX_WORKER_THREADS:-1}"
        --domain "${POWERFLEX_DOMAIN:-0}" --prefix "${POWERFLEX_PREFIX:-powerflex}"
        --health-file /run/powerflex/health.json
    restart: on-failure
    healthcheck:
      # The string (shell) form: podman-compose 1.0.3 consumes the list form of the first
      # replica in place, and then refuses the second replica's ("unknown healthcheck test type").
      test: check-health /run/powerflex/health.json --max-age 15
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 20s

  controller:
    <<: *powerflex
    # Waits for every step's model, drives the cycle (Algorithm 2) and writes trajectory.csv
    # and summary.json; exits 0 (feasible) or 3 (infeasible).
    command:
      - powerflex-controller
      - --job
      - ${POWERFLEX_JOB:-udds-flexible}
      - --out
      - /var/lib/powerflex/controller/${POWERFLEX_JOB:-udds-flexible}
      - --domain
      - "${POWERFLEX_DOMAIN:-0}"
      - --prefix
      - ${POWERFLEX_PREFIX:-powerflex}
      - --timeout
      - "3600"
      - --health-file
      - /run/powerflex/health.json
    restart: "no"
    volumes:
      - powerflex-data:/var/lib/powerflex

volumes:
  powerflex-data:

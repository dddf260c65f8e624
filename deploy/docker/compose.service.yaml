# The training service on one Docker host: a Fast DDS discovery server, one long-running
# powerflex-coordinator --service (its state on the volume, so a restart resumes every job), N
# workers that take tasks of any job, and an online controller that drives UDDS in real time,
# submitting the next 60 s of its plan every 20 s.
#
#   docker compose -f deploy/docker/compose.service.yaml up --build --scale worker=2
#
# More jobs come from `powerflex submit` in any container on the network (or any participant
# that speaks the IDL). The online drive's outputs (summary.json, horizons.csv, steps.csv,
# trajectory.csv) are on `powerflex-data` under /var/lib/powerflex/online. The one-job run is
# compose.yaml. Validated with `docker-compose config` and the binaries' options
# (tests/deploy); not run with a container engine here.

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
    command: ["fast-discovery-server", "-i", "0", "-l", "0.0.0.0", "-p", "11811"]
    stop_signal: SIGINT
    restart: unless-stopped
    healthcheck:
      test: ["CMD", "sh", "-c", "grep -qi ':2E23 ' /proc/net/udp"]
      interval: 5s
      timeout: 2s
      retries: 3

  training-service:
    <<: *powerflex
    command:
      - powerflex-coordinator
      - --service
      - --state-dir
      - /var/lib/powerflex/service
      - --max-running
      - "${POWERFLEX_MAX_RUNNING:-4}"
      - --max-queued
      - "${POWERFLEX_MAX_QUEUED:-64}"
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
      start_period: 10s

  worker:
    <<: *powerflex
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
      test: check-health /run/powerflex/health.json --max-age 15
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 20s

  online-controller:
    <<: *powerflex
    command:
      - powerflex-controller
      - --online
      - --config
      - /usr/local/share/powerflex/configs/online.toml
      - --cycle
      - /usr/local/share/powerflex/data/${POWERFLEX_CYCLE:-cycle_udds.csv}
      - --horizon
      - "${POWERFLEX_HORIZON:-60}"
      - --renew
      - "${POWERFLEX_RENEW:-20}"
      - --time-scale
      - "${POWERFLEX_TIME_SCALE:-1}"
      - --job-prefix
      - ${POWERFLEX_JOB_PREFIX:-online}
      - --out
      - /var/lib/powerflex/online
      - --domain
      - "${POWERFLEX_DOMAIN:-0}"
      - --prefix
      - ${POWERFLEX_PREFIX:-powerflex}
      - --health-file
      - /run/powerflex/health.json
    restart: "no"
    volumes:
      - powerflex-data:/var/lib/powerflex

volumes:
  powerflex-data:

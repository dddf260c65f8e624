# The training service on one Docker host, secured with DDS Security: a one-shot `pki`
# service (the certificates, made at the first `up`), one long-running powerflex-coordinator
# --service (its state on the volume, so a restart resumes every job), N workers that take
# tasks of any job, and an online controller that drives UDDS in real time, submitting the
# next 60 s of its plan every 20 s.
#
#   docker compose -f deploy/docker/compose.service.yaml up --build --scale worker=2
#
# DDS Security as in compose.yaml (deploy/security/README.md, "Deployments"): the service runs
# with the coordinator identity, the workers with the worker identity, the online controller
# with the client identity (it publishes job requests and reads progress and models), each
# with only its role's files mounted read-only. Unsecured, for debugging only:
#   POWERFLEX_SECURITY=off docker compose -f deploy/docker/compose.service.yaml up
# Discovery: unicast to the training service (POWERFLEX_PEERS). More jobs come from
# `powerflex submit` in a container on the network with the client identity (the volume
# powerflex-pki-client, POWERFLEX_ROLE=client, POWERFLEX_PEERS=training-service). The online
# drive's outputs (summary.json, horizons.csv, steps.csv, trajectory.csv) are on
# `powerflex-data` under /var/lib/powerflex/online. The one-job run is compose.yaml. Validated
# with `docker-compose config` and the binaries' options (tests/deploy); not run with a
# container engine here.

x-powerflex: &powerflex
  image: powerflex:${POWERFLEX_IMAGE_TAG:-0.1.0}
  depends_on:
    pki:
      condition: service_completed_successfully

services:
  pki:
    image: powerflex:${POWERFLEX_IMAGE_TAG:-0.1.0}
    build:
      context: ../..
      dockerfile: deploy/docker/Dockerfile
    command:
      - /usr/local/share/powerflex/security/install-pki.sh
      - /var/lib/powerflex-pki/ca
      - /var/lib/powerflex-pki
      - --prefix
      - ${POWERFLEX_PREFIX:-powerflex}
      - --domain
      - "${POWERFLEX_DOMAIN:-0}"
    restart: "no"
    volumes:
      - powerflex-pki-ca:/var/lib/powerflex-pki/ca
      - powerflex-pki-coordinator:/var/lib/powerflex-pki/coordinator
      - powerflex-pki-worker:/var/lib/powerflex-pki/worker
      - powerflex-pki-client:/var/lib/powerflex-pki/client

  training-service:
    <<: *powerflex
    environment:
      POWERFLEX_SECURITY: ${POWERFLEX_SECURITY:-on}
      POWERFLEX_ROLE: coordinator
    command:
      - powerflex-coordinator
      - --service
      - --state-dir
      - /var/lib/powerflex/service
      - --max-running
      - "${POWERFLEX_MAX_RUNNING:-4}"
      - --max-queued
      - "${POWERFLEX_MAX_QUEUED:-64}"
      - --retain-finished
      - "${POWERFLEX_RETAIN_FINISHED:-16}"
      - --domain
      - "${POWERFLEX_DOMAIN:-0}"
      - --prefix
      - ${POWERFLEX_PREFIX:-powerflex}
      - --health-file
      - /run/powerflex/health.json
    restart: on-failure
    volumes:
      - powerflex-data:/var/lib/powerflex
      - powerflex-pki-coordinator:/etc/powerflex/pki:ro
    healthcheck:
      test: ["CMD", "check-health", "/run/powerflex/health.json", "--max-age", "15"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 10s

  worker:
    <<: *powerflex
    environment:
      POWERFLEX_SECURITY: ${POWERFLEX_SECURITY:-on}
      POWERFLEX_ROLE: worker
      POWERFLEX_PEERS: training-service
    command:
      - sh
      - -c
      - >-
        exec powerflex-worker --id "$$POWERFLEX_WORKER_ID"
        --threads "${POWERFLEX_WORKER_THREADS:-1}"
        --domain "${POWERFLEX_DOMAIN:-0}" --prefix "${POWERFLEX_PREFIX:-powerflex}"
        --health-file /run/powerflex/health.json
    restart: on-failure
    volumes:
      - powerflex-pki-worker:/etc/powerflex/pki:ro
    healthcheck:
      test: check-health /run/powerflex/health.json --max-age 15
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 20s

  online-controller:
    <<: *powerflex
    environment:
      POWERFLEX_SECURITY: ${POWERFLEX_SECURITY:-on}
      POWERFLEX_ROLE: client
      POWERFLEX_PEERS: training-service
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
      - powerflex-pki-client:/etc/powerflex/pki:ro

volumes:
  powerflex-data:
  powerflex-pki-ca:
  powerflex-pki-coordinator:
  powerflex-pki-worker:
  powerflex-pki-client:

# powerflex on one Docker host, secured with DDS Security: a one-shot `pki` service that makes
# the certificates at the first `up`, a coordinator that trains one job, N workers and a
# controller that drives the cycle with the trained models.
#
#   docker compose -f deploy/docker/compose.yaml up --build --scale worker=4
#
# DDS Security (deploy/security/README.md, "Deployments"): `pki` runs
# deploy/security/install-pki.sh, which makes the PKI (make-pki.sh, for POWERFLEX_PREFIX and
# POWERFLEX_DOMAIN) into the volume `powerflex-pki-ca` when it holds none yet, and copies each
# role's certificate, private key, signed permissions, the CA certificate and the signed
# governance into that role's volume. Each process mounts only its role's volume, read-only, at
# /etc/powerflex/pki; the entrypoint renders its secured profile from it (POWERFLEX_ROLE).
# Nothing secret is in the image. To run without DDS Security (debugging only):
#   POWERFLEX_SECURITY=off docker compose -f deploy/docker/compose.yaml up
# Discovery: simple discovery, each process announcing itself by unicast to the coordinator
# (POWERFLEX_PEERS; the coordinator answers every participant that announced itself). A Fast DDS
# discovery server cannot be used with DDS Security in Fast DDS 2.9.1 (it aborts, measured).
# Workers take their id from the container hostname, so --scale needs no per-replica settings.
# The job directory (checkpoints steps/phi_<k>.json, fits.csv, reach.csv, model_set.json,
# summary.json) and the controller's outputs are on the volume `powerflex-data`, mounted at
# /var/lib/powerflex. Job settings come from the environment (defaults below), e.g.
#   POWERFLEX_MODE=fixed POWERFLEX_JOB=udds-fixed docker compose ... up
# Run where this was written with Debian's podman-compose 1.0.3 and podman 4.3 (no Docker
# engine there): tests/container/container_test.sh starts it with two workers (podman-compose
# ignores --scale: an override file sets deploy.replicas) and checks the job's model_digest.
# Not run with Docker Compose itself; tests/deploy validates it with `docker-compose config`.
# tests/security/security_test.sh (case deployment) runs the same entrypoint, install-pki.sh
# invocation and commands on the host with an unauthenticated participant beside them.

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
    # The install-time step: the PKI once (kept on powerflex-pki-ca, CA key included, mounted
    # here only), each role's files into its own volume at every start.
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
      - powerflex-pki-controller:/var/lib/powerflex-pki/controller

  coordinator:
    <<: *powerflex
    environment:
      POWERFLEX_SECURITY: ${POWERFLEX_SECURITY:-on}
      POWERFLEX_ROLE: coordinator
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
      - powerflex-pki-coordinator:/etc/powerflex/pki:ro
    healthcheck:
      test: ["CMD", "check-health", "/run/powerflex/health.json", "--max-age", "15"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 30s

  worker:
    <<: *powerflex
    environment:
      POWERFLEX_SECURITY: ${POWERFLEX_SECURITY:-on}
      POWERFLEX_ROLE: worker
      POWERFLEX_PEERS: coordinator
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
    volumes:
      - powerflex-pki-worker:/etc/powerflex/pki:ro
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
    environment:
      POWERFLEX_SECURITY: ${POWERFLEX_SECURITY:-on}
      POWERFLEX_ROLE: controller
      POWERFLEX_PEERS: coordinator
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
      - powerflex-pki-controller:/etc/powerflex/pki:ro

volumes:
  powerflex-data:
  powerflex-pki-ca:
  powerflex-pki-coordinator:
  powerflex-pki-worker:
  powerflex-pki-controller:

# syntax=docker/dockerfile:1
# powerflex service image: Debian 12, Debian packages only, two stages.
#
#   docker build -f deploy/docker/Dockerfile -t powerflex:0.1.0 .     (from the repository root)
#
#   podman build -f deploy/docker/Dockerfile --ignorefile deploy/docker/Dockerfile.dockerignore \
#     -t powerflex:0.1.0 .                                              (podman 4.3, Debian 12)
#
# The build stage installs the compile dependencies (deploy/install-deps.sh --build-only),
# builds the three processes and the `powerflex` tool with CMake (tests and benchmarks off) and
# installs them with `cmake --install`: the runtime component (binaries, check-health, data/,
# configs/, the Fast DDS profiles and make_profiles.py) and the container component (this
# image's entrypoint), as cmake/PowerflexInstall.cmake lists them. The runtime stage has only
# the shared libraries they link (Fast DDS 2.9, fastcdr, OpenMP, spdlog/fmt, toml++),
# fastdds-tools for fast-discovery-server, python3 for the entrypoint's profile rendering and
# the health check, openssl for the PKI (deploy/security/make-pki.sh, run by compose's pki
# service), and what the build stage installed. No certificate or key is in the image: they are
# made at install time (deploy/security/README.md, "Deployments").
# Built and run with Debian's podman (no Docker engine where these files were written):
# tests/container/container_test.sh builds this file as it is and runs compose.yaml with it.
# Not tried with Docker itself. See docs/user-guide.md.

FROM debian:12 AS build
ENV DEBIAN_FRONTEND=noninteractive
WORKDIR /src
COPY deploy/install-deps.sh deploy/install-deps.sh
RUN ./deploy/install-deps.sh --build-only && rm -rf /var/lib/apt/lists/*
COPY . .
# Only the targets the image runs, then `cmake --install` of the runtime component (binaries,
# check-health, data/, configs/, the profiles and make_profiles.py) and of the container
# component (the entrypoint) into /stage; the install prefix is the one compiled in.
RUN cmake -S . -B /build -G Ninja -DCMAKE_BUILD_TYPE=Release -DCMAKE_INSTALL_PREFIX=/usr/local \
      -DPOWERFLEX_BUILD_TESTS=OFF -DPOWERFLEX_BUILD_BENCH=OFF \
 && cmake --build /build -j"$(nproc)" --target powerflex powerflex-coordinator powerflex-worker \
      powerflex-controller \
 && DESTDIR=/stage cmake --install /build --component runtime \
 && DESTDIR=/stage cmake --install /build --component container

FROM debian:12 AS runtime
ENV DEBIAN_FRONTEND=noninteractive
# Idle OpenMP threads sleep instead of spinning (docs/performance.md: the coordinator's fit
# thread otherwise competes with workers on the same cores).
ENV OMP_WAIT_POLICY=passive
RUN apt-get update \
 && apt-get install -y --no-install-recommends \
      libfastrtps2.9 libfastcdr1 libgomp1 libspdlog1.10 libfmt9 libtomlplusplus3 \
      fastdds-tools python3 openssl \
 && rm -rf /var/lib/apt/lists/*
COPY --from=build /stage/ /
# The processes find data/ and the default profiles under /usr/local/share/powerflex (the
# install prefix compiled in); jobs and outputs go to the volume at /var/lib/powerflex; the
# rendered profile and the health file to /run/powerflex; a role's PKI files are mounted at
# /etc/powerflex/pki; compose's pki service writes to volumes under /var/lib/powerflex-pki
# (both made here owned by powerflex, so that a new volume is, whichever container mounts it
# first).
RUN useradd --system --uid 10001 --home-dir /var/lib/powerflex --shell /usr/sbin/nologin powerflex \
 && mkdir -p /var/lib/powerflex /run/powerflex /etc/powerflex/pki \
      /var/lib/powerflex-pki/ca /var/lib/powerflex-pki/coordinator /var/lib/powerflex-pki/worker \
      /var/lib/powerflex-pki/controller /var/lib/powerflex-pki/client \
 && chmod 700 /var/lib/powerflex-pki/ca \
 && chown -R powerflex:powerflex /var/lib/powerflex /run/powerflex /var/lib/powerflex-pki \
      /etc/powerflex/pki
USER powerflex
WORKDIR /var/lib/powerflex
VOLUME ["/var/lib/powerflex"]
ENTRYPOINT ["/usr/local/bin/powerflex-entrypoint"]
CMD ["powerflex", "--help"]

# xev-bench in a container: `bench` is the entry point, run as the unprivileged user `bench`.
#   docker build -f docker/Dockerfile -t xev-bench .        (from the repository root)
#   docker run --rm -v "$PWD/recordings:/data:ro" xev-bench replay S2.blf --bus virtual:demo --speed max
# The recordings are not in the image (.dockerignore): mount them. When a run needs
# --network host, --cap-add, --ulimit rtprio or -it: docs/docker.md.

# Python 3.11.14 on Debian 12, by digest, so a rebuild starts from the same base. The digest
# is the one other projects' Dockerfiles pin for this tag, not read from the registry here:
# compare with `docker buildx imagetools inspect python:3.11.14-slim-bookworm`. To move on,
# change the tag and the digest together.
ARG PYTHON_IMAGE=python:3.11.14-slim-bookworm@sha256:65a93d69fa75478d554f4ad27c85c1e69fa184956261b4301ebaf6dbb0a3543d

# --- build: the wheel (a plain `pip install .` carries dbc/, plants/ and sessions/) ---
FROM ${PYTHON_IMAGE} AS build
WORKDIR /src
COPY . .
RUN pip wheel --no-cache-dir --no-deps --wheel-dir /wheels .

# --- runtime: the wheel and its extras in a venv, no source tree ---
FROM ${PYTHON_IMAGE}

# The extras a bench user needs: mf4 (.mf4 logs), plot (--plot). Later extras go on this line.
ARG BENCH_EXTRAS=mf4,plot

# iproute2: see and set up vcan/can devices (ip link); can-utils: candump/cangen/canplayer
# beside the bench on the same bus. Not pinned to versions: bookworm's current ones (with
# its security fixes) at build time.
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends iproute2 can-utils \
 && rm -rf /var/lib/apt/lists/*

# uid 1000, the usual first user on a Linux host: what it writes to a mounted folder is
# yours. /out is the bench user's, so a named volume mounted there is writable too.
RUN useradd --create-home --uid 1000 --user-group --shell /bin/bash bench \
 && install -d -o bench -g bench /out

COPY --from=build /wheels /tmp/wheels
RUN set -- /tmp/wheels/xev_bench-*.whl \
 && python -m venv /opt/venv \
 && /opt/venv/bin/pip install --no-cache-dir --disable-pip-version-check "$1[${BENCH_EXTRAS}]" \
 && rm -rf /tmp/wheels

# PYTHONUNBUFFERED: summaries and errors reach `docker logs` as they are printed;
# MPLCONFIGDIR: matplotlib's cache in a place any --user can write
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    MPLCONFIGDIR=/tmp/matplotlib

# numeric (the user bench), so a runtime can tell it is not root without reading /etc/passwd
USER 1000:1000
# your recordings (read-only); write results to a second mount, e.g. -v "$PWD/out:/out"
WORKDIR /data
ENTRYPOINT ["bench"]
CMD ["--help"]

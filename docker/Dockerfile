# xev-bench in a container: `bench` is the entry point.
#   docker build -f docker/Dockerfile -t xev-bench .        (from the repository root)
#   docker run --rm xev-bench --help
# The install steps are the README's ("python3 -m venv .venv && .venv/bin/pip install -e ."),
# so the image runs the same tested path. For SocketCAN (vcan0, can0) the container needs the
# host's network namespace: see docker/compose.yaml.
FROM python:3.11-slim

# iproute2: create and bring up vcan/can devices from inside the container (ip link);
# can-utils: candump/cangen/canplayer beside the bench on the same bus.
RUN apt-get update \
 && apt-get install -y --no-install-recommends iproute2 can-utils \
 && rm -rf /var/lib/apt/lists/*

WORKDIR /opt/xev-bench
COPY . .
RUN python3 -m venv .venv && .venv/bin/pip install --no-cache-dir -e .
ENV PATH=/opt/xev-bench/.venv/bin:$PATH

# recordings, results and DBC files of your own: mount them here
WORKDIR /data
ENTRYPOINT ["bench"]
CMD ["--help"]

# xev-bench on a host with SocketCAN (Linux with the vcan module, or a real CAN adapter).
#   mkdir -p out                                        # before the first run: see `out` below
#   docker compose -f docker/compose.yaml up            # vcan0 + a replay looping onto it
#   docker compose -f docker/compose.yaml run --rm bench record --bus vcan0 /out/drive.blf --duration 10
#   docker compose -f docker/compose.yaml run --rm bench dash --bus vcan0 --vehicle c30_diesel
# network_mode: host puts the containers in the host's network namespace, where vcan0/can0
# live; NET_ADMIN lets the `vcan` service create and bring up the device (the host kernel
# loads the vcan module on demand; if it cannot, run `sudo modprobe vcan` on the host).
# When each setting is needed, and the same with `docker run`: docs/docker.md.
name: xev-bench

x-bench: &bench
  image: xev-bench
  build:
    context: ..
    dockerfile: docker/Dockerfile
  network_mode: host
  # the image's user is uid 1000; BENCH_UID/BENCH_GID=$(id -u)/$(id -g) if yours differs,
  # so that what lands in out/ is yours
  user: "${BENCH_UID:-1000}:${BENCH_GID:-1000}"
  # lets --realtime run its sender under SCHED_FIFO as this non-root user (no capability
  # needed: RLIMIT_RTPRIO); without --realtime it changes nothing
  ulimits:
    rtprio: 99
  volumes:
    # the recordings, read-only, as the working folder: `replay S2.blf`
    - ../recordings:/data:ro
    # results: create out/ first, or Docker creates it owned by root and the bench cannot write
    - ../out:/out

services:
  # one-shot: create vcan0 and vcan1 if they are missing, and bring them up (as root: ip link
  # needs NET_ADMIN, which only root in the container holds)
  vcan:
    <<: *bench
    user: root
    cap_add: [NET_ADMIN]
    volumes: []
    entrypoint: ["sh", "-ec"]
    command:
      - |
        for dev in vcan0 vcan1; do
          ip link show "$$dev" >/dev/null 2>&1 || ip link add dev "$$dev" type vcan
          ip link set "$$dev" up
        done
        ip -br link show type vcan

  # example: the recorded drive, looped forever onto vcan0 with its own timing
  replay:
    <<: *bench
    depends_on:
      vcan:
        condition: service_completed_successfully
    command: ["replay", "S2.blf", "--bus", "vcan0", "--loop", "0"]
    restart: unless-stopped

  # `docker compose run --rm bench COMMAND ...` for any other subcommand (`run` gives it a
  # terminal, which `bench dash` needs)
  bench:
    <<: *bench
    profiles: [tools]
    depends_on:
      vcan:
        condition: service_completed_successfully

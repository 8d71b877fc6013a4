# xev-bench on a host with SocketCAN (Linux with the vcan module, or a real CAN adapter).
#   docker compose -f docker/compose.yaml up            # vcan0 + a replay looping onto it
#   docker compose -f docker/compose.yaml run --rm bench record --bus vcan0 out/drive.blf --duration 10
# network_mode: host puts the containers in the host's network namespace, where vcan0/can0
# live; NET_ADMIN lets the `vcan` service create and bring up the device (the host kernel
# loads the vcan module on demand; if it cannot, run `sudo modprobe vcan` on the host).
name: xev-bench

x-bench: &bench
  image: xev-bench
  build:
    context: ..
    dockerfile: docker/Dockerfile
  network_mode: host
  volumes:
    - ../recordings:/data/recordings:ro
    - ../dbc:/data/dbc:ro
    - ../plants:/data/plants:ro
    - ../out:/data/out

services:
  # one-shot: create vcan0 and vcan1 if they are missing, and bring them up
  vcan:
    <<: *bench
    cap_add: [NET_ADMIN]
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
    command: ["replay", "recordings/S2.blf", "--bus", "vcan0", "--loop", "0"]
    restart: unless-stopped

  # `docker compose run --rm bench COMMAND ...` for any other subcommand
  bench:
    <<: *bench
    profiles: [tools]
    depends_on:
      vcan:
        condition: service_completed_successfully

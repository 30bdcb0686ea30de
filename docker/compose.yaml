# Agile-VLA on one network: a Zenoh router, the station, and simulated cells, every link mutual
# TLS with the cell's CA. Bring-up, keys and a Jetson cell: docker/README.md.
#
#   AGILE_KEYS=$PWD/keys podman-compose -f docker/compose.yaml up -d
#
# Each node sees only its own key: ca.pem, and <name>.pem / <name>.key mounted as node.pem /
# node.key (`agile-station certs init --dir keys`, then `certs issue --dir keys --robot cell-1`
# etc.; owned by uid 10001, the images' user). A missing key file stops that node at start-up
# with the file named; restarts are bounded (on-failure:3), so a misconfigured node ends
# instead of looping.
#
# The router holds the access policy (config/router.json5, from `agile-station router-config`):
# only the station commands a cell; a cell speaks only under its own id.
#
# A cell is an explicit service, not a `--scale` replica: its certificate names its robot id,
# and two replicas cannot hold one identity (the second is refused as a duplicate robot_id).
# Add cells by copying a cell-N block with its own id and key files, then regenerate the
# router's policy with the new id.

name: agile-vla

x-cell: &cell
  image: ${AGILE_EDGE_IMAGE:-localhost/agile-vla/edge:latest}
  depends_on: [router]
  restart: on-failure:3
  stop_grace_period: 15s

services:
  router:
    # The Eclipse image, or docker/zenohd.Dockerfile's build of the same release.
    image: ${ZENOH_IMAGE:-docker.io/eclipse/zenoh:1.10.1}
    command: ["-c", "/etc/zenoh/router.json5"]
    restart: on-failure:3
    ports:
      - "${AGILE_ROUTER_PORT:-7447}:7447"
    volumes:
      - ./config/router.json5:/etc/zenoh/router.json5:ro
      - ${AGILE_KEYS:-./keys}/ca.pem:/etc/zenoh/certs/ca.pem:ro
      - ${AGILE_KEYS:-./keys}/router.pem:/etc/zenoh/certs/node.pem:ro
      - ${AGILE_KEYS:-./keys}/router.key:/etc/zenoh/certs/node.key:ro

  station:
    image: ${AGILE_STATION_IMAGE:-localhost/agile-vla/station:latest}
    command: ["serve", "--config", "/etc/agile/station.toml"]
    depends_on: [router]
    restart: on-failure:3
    stop_grace_period: 15s
    volumes:
      - ./config/station.toml:/etc/agile/station.toml:ro
      - ${AGILE_KEYS:-./keys}/ca.pem:/etc/agile/keys/ca.pem:ro
      - ${AGILE_KEYS:-./keys}/station.pem:/etc/agile/keys/node.pem:ro
      - ${AGILE_KEYS:-./keys}/station.key:/etc/agile/keys/node.key:ro
      - station-data:/var/lib/agile

  cell-1:
    <<: *cell
    command: ["run", "--config", "/etc/agile/edge.toml", "--set", "robot_id=cell-1"]
    healthcheck:
      test: ["CMD", "agile-edge", "health", "--config", "/etc/agile/edge.toml", "--set", "robot_id=cell-1"]
      interval: 15s
      timeout: 10s
      start_period: 30s
      retries: 3
    volumes:
      - ./config/edge.toml:/etc/agile/edge.toml:ro
      - ${AGILE_KEYS:-./keys}/ca.pem:/etc/agile/keys/ca.pem:ro
      - ${AGILE_KEYS:-./keys}/cell-1.pem:/etc/agile/keys/node.pem:ro
      - ${AGILE_KEYS:-./keys}/cell-1.key:/etc/agile/keys/node.key:ro

  cell-2:
    <<: *cell
    command: ["run", "--config", "/etc/agile/edge.toml", "--set", "robot_id=cell-2"]
    healthcheck:
      test: ["CMD", "agile-edge", "health", "--config", "/etc/agile/edge.toml", "--set", "robot_id=cell-2"]
      interval: 15s
      timeout: 10s
      start_period: 30s
      retries: 3
    volumes:
      - ./config/edge.toml:/etc/agile/edge.toml:ro
      - ${AGILE_KEYS:-./keys}/ca.pem:/etc/agile/keys/ca.pem:ro
      - ${AGILE_KEYS:-./keys}/cell-2.pem:/etc/agile/keys/node.pem:ro
      - ${AGILE_KEYS:-./keys}/cell-2.key:/etc/agile/keys/node.key:ro

volumes:
  station-data:

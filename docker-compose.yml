# agv-nav on Docker Compose: a Zenoh router (the official image, with the access-control
# config of this repo) and the planner, traffic layer, DWA and simulator built from this repo's
# Dockerfile.
#
#   docker compose up --build
#   agv-nav goal --connect tcp/127.0.0.1:7447 --user operator --password change-me-operator 23.5 23.5 --wait
#
# Validated against the Compose Specification (tests/test_compose.py); not run here.
# Change the passwords in services/common/config/users.txt and the *_PASSWORD variables below.
name: agv-nav

x-agv-node: &agv-node
  build:
    context: .
    dockerfile: Dockerfile
  image: agv-nav:0.1.0
  init: true
  restart: unless-stopped
  depends_on:
    - router
  networks:
    - agv

services:
  router:
    image: eclipse/zenoh:1.10.1
    init: true
    restart: unless-stopped
    # the image's entrypoint passes its arguments to zenohd
    command: ["-c", "/etc/zenoh/router-acl.json5"]
    working_dir: /etc/zenoh  # relative paths of the config (users.txt) resolve here
    volumes:
      - ./services/common/config:/etc/zenoh:ro
    environment:
      RUST_LOG: warn
    ports:
      - "7447:7447"
    networks:
      - agv

  planner:
    <<: *agv-node
    command: ["planner", "--connect", "tcp/router:7447"]
    environment:
      AGV_NAV_USER: planner
      AGV_NAV_PASSWORD: ${AGV_NAV_PLANNER_PASSWORD:-change-me-planner}

  traffic:
    <<: *agv-node
    command: ["traffic", "--connect", "tcp/router:7447"]
    environment:
      AGV_NAV_USER: traffic
      AGV_NAV_PASSWORD: ${AGV_NAV_TRAFFIC_PASSWORD:-change-me-traffic}

  dwa:
    <<: *agv-node
    command: ["dwa", "--robot", "agv1", "--connect", "tcp/router:7447"]
    environment:
      AGV_NAV_USER: dwa
      AGV_NAV_PASSWORD: ${AGV_NAV_DWA_PASSWORD:-change-me-dwa}

  sim:
    <<: *agv-node
    command: ["sim", "--map", "paper25", "--random-obstacles", "10", "--record", "/recordings/sim.rrd",
              "--connect", "tcp/router:7447"]
    environment:
      AGV_NAV_USER: sim
      AGV_NAV_PASSWORD: ${AGV_NAV_SIM_PASSWORD:-change-me-sim}
    volumes:
      - recordings:/recordings

volumes:
  recordings: {}

networks:
  agv: {}

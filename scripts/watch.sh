#!/usr/bin/env bash
# The search on a map in the browser (see wisar_sim/web/server.py):
#   scripts/watch.sh --port PORT [--host HOST] [--scenario NAME|FILE]   join the running team
#   scripts/watch.sh --bag BAG [--port PORT]                            open a recording
# Run it with the team's ROS_DOMAIN_ID; then open http://127.0.0.1:PORT/.
source "$(dirname "$0")/_common.sh"
wisar_env
exec wisar_watch "$@"

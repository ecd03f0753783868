#!/usr/bin/env bash
# wisar_replay (see wisar_sim/replay.py); arguments pass through: --help lists them.
#   scripts/replay.sh --scenario example1 --out DIR     a headless mission
#   scripts/replay.sh --bag BAG --out DIR                a ROS run recorded with run_team.sh --record
source "$(dirname "$0")/_common.sh"
wisar_env
exec wisar_replay "$@"

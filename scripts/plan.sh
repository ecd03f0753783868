#!/usr/bin/env bash
# Plan a scenario's team: scripts/plan.sh --scenario NAME|FILE [--method proposed|am1|am2|proposed_plus]
#   [--plot FILE.png] [--json]   (see wisar_plan --help)
source "$(dirname "$0")/_common.sh"
wisar_env
exec wisar_plan "$@"

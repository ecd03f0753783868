#!/usr/bin/env bash
# wisar_sweep (see wisar_sim/sweep.py): the comparison over the product of scenario settings;
# arguments pass through: --help lists them.
source "$(dirname "$0")/_common.sh"
wisar_env
exec wisar_sweep "$@"

#!/usr/bin/env bash
# A scenario's curves and plans for the field: scripts/export.sh --scenario FILE [--seed S]
#   --times T... [--percentiles P...] --out DIR   (GeoJSON, KML, GPX, QGroundControl .plan;
#   see wisar_export --help and docs/geo.md)
source "$(dirname "$0")/_common.sh"
wisar_env
exec wisar_export "$@"

#!/usr/bin/env bash
# Simulated buildings that lintel trains on (issue 18): their parameters lie
# outside the defaults of `lintel simulate` on purpose (door widths 0.6-1.8 m,
# corridors 1.2-4 m wide, more clutter), so that a learned model has seen
# doors narrower and wider than radish-rm's 0.77-1.34 m. Seeds 101-104: never
# the seeds of the recordings lintel is scored on (recordings/*.mcap: 1 and
# the corridor; eval/simulated.sh: 2-5 and 7).
#   bash eval/train-sims.sh [LINTEL] [DIR]      # prints the recordings' paths
set -euo pipefail
. "$(dirname "$0")/sim-building.sh"
sims_init target/train-sims "$@"
make() { # name seed flags...
  local out="$DIR/$1.mcap"; shift
  sim_building "$out" "$@"
  echo "$out"
}
make wide101 101 --door-width 0.6:1.8
make wide102 102 --door-width 0.6:1.8 --corridor-width 1.2:4 --clutter 3
make wide103 103 --door-width 0.6:1.8 --corridor-width 1.2:4
make wide104 104 --door-width 0.6:1.8 --clutter 3

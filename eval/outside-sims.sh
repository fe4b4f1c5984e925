#!/usr/bin/env bash
# Simulated buildings drawn outside the parameters the default model was
# trained on (issue 18; eval/train-sims.sh trains on doors 0.6-1.8 m wide,
# corridors 1.2-4 m, up to 3 clutter objects per 10 m): doors wider and
# narrower than any trained door, wider corridors, more clutter. Fixed
# before any was scored (1.9 m is the widest door the simulator fits in a
# room of 2.5 m frontage); seeds 201-204 are used nowhere else (session 17
# judged its change on a second draw, seeds 301-304: OUTSIDE_SEEDS=300,
# into target/outside-sims-300). Nothing is
# learned or chosen on them: they are scored with `--fixed`. (Corridors of
# 4-4.5 m: the office layout needs corridors of 12 m for wider ones.)
# Each is drawn twice from its seed: as `NAME.mcap` with the changed
# parameter, and as `base-NAME.mcap` with the simulator's defaults (doors
# 0.7-1.2 m, corridors 1.5-3 m, 1.5 clutter objects per 10 m), so that its
# row can say what the change alone costs.
#   bash eval/outside-sims.sh [LINTEL] [DIR]    # prints the recordings' paths
set -euo pipefail
. "$(dirname "$0")/sim-building.sh"
S0="${OUTSIDE_SEEDS:-200}"
if [ "$S0" = 200 ]; then sims_init target/outside-sims "$@"; else sims_init "target/outside-sims-$S0" "$@"; fi
make() { # name seed flags...
  local out="$DIR/$1.mcap" base="$DIR/base-$1.mcap"; shift
  local seed="$1"; shift
  sim_building "$out" "$seed" "$@"
  sim_building "$base" "$seed"
  echo "$base"
  echo "$out"
}
make "doors-wide$((S0 + 1))" $((S0 + 1)) --door-width 1.7:1.9
make "doors-narrow$((S0 + 2))" $((S0 + 2)) --door-width 0.5:0.7
make "corridors-wide$((S0 + 3))" $((S0 + 3)) --corridor-width 4:4.5
make "clutter$((S0 + 4))" $((S0 + 4)) --clutter 5

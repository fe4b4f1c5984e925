# Sourced by eval/train-sims.sh and eval/outside-sims.sh, which take
# [LINTEL] [DIR] and print the paths of the recordings they draw.
#   sims_init DEFAULT_DIR [LINTEL] [DIR]   # from the project root; sets LINTEL, DIR
#   sim_building OUT.mcap SEED [simulate flags...]   # one office building, unless there
sims_init() {
  cd "$(dirname "${BASH_SOURCE[0]}")/.."
  LINTEL="${2:-target/release/lintel}"
  DIR="${3:-$1}"
  mkdir -p "$DIR"
}
sim_building() {
  local out="$1" seed="$2"; shift 2
  [ -f "$out" ] || "$LINTEL" simulate --out "$out" --layout office --seed "$seed" \
    --speed 0.8 --scan-rate 4 "$@" >/dev/null
}

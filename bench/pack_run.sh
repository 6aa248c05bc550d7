#!/usr/bin/env bash
# pack_run.sh RUN_DIR OUT_DIR [PART]: packs a run folder so that it can be resumed on another
# machine, into OUT_DIR/run.tar.gz, split into run.tar.gz.part-NN of PART bytes (15M by default;
# a size numfmt --from=iec reads: 15M, 2K, 1048576) where it is larger: a device call brings back
# 8 files of 16 MiB at most, 64 MiB in all. A pack larger than MAX_BYTES (the environment's, 60M
# by default: room for log.txt beside it) is refused, as such a call would bring it back in part.
# GNU coreutils (numfmt, split, stat -c), as on the device and CI.
# Packed: everything a resume reads, that is the newest complete checkpoint, checkpoints/best.json
# (the selection and the wall-clock so far), config.json, the logs and the exported policies; left
# behind: older checkpoints, an unfinished write (orbax's STEP.orbax-checkpoint-tmp-*) and the run
# lock. With STRIP=1 a run that keeps full checkpoints (its replay, 360 MB per seed of the paper
# preset) is packed portable: a copy of those files is staged in TMPDIR and its checkpoint written
# again without the replay and the envs' state (bench/strip_run.py, run by $PYTHON, python3 by
# default), as --checkpoint_buffer=false writes it; the run folder itself is left as it was, to
# resume exactly on this machine. Without STRIP the files are packed as they are (a run written with
# --checkpoint_buffer=false). Unpack with `mkdir -p runs && cat OUT_DIR/run.tar.gz* | tar -xzf - -C runs`.
set -euo pipefail
(( $# >= 2 )) || { echo "usage: pack_run.sh RUN_DIR OUT_DIR [PART]" >&2; exit 2; }
DIR=${1%/} OUT_DIR=$2 PART=${3:-15M}
PART_BYTES=$(numfmt --from=iec "$PART" 2>/dev/null) && (( PART_BYTES > 0 )) \
  || { echo "pack_run.sh: PART=$PART: a size such as 15M" >&2; exit 2; }
MAX=$(numfmt --from=iec "${MAX_BYTES:-60M}" 2>/dev/null) \
  || { echo "pack_run.sh: MAX_BYTES=$MAX_BYTES: a size such as 60M" >&2; exit 2; }
STRIP=${STRIP:-0}
[[ $STRIP == 0 || $STRIP == 1 ]] || { echo "pack_run.sh: STRIP=$STRIP: 0 or 1" >&2; exit 2; }
NEWEST=$(ls "$DIR/checkpoints" 2>/dev/null | grep -x '[0-9][0-9]*' | sort -n | tail -1 || true)
[[ -n $NEWEST ]] || { echo "pack_run.sh: $DIR holds no complete checkpoint" >&2; exit 2; }
PARENT=$(dirname "$DIR") NAME=$(basename "$DIR")
# On any failure nothing half-made is left in OUT_DIR (a call would bring it back as if whole).
LIST=$(mktemp) STAGE="" PACKED=0
cleanup() {
  rm -f "$LIST"; [[ -z $STAGE ]] || rm -rf "$STAGE"
  (( PACKED )) || rm -f "$OUT_DIR"/run.tar.gz "$OUT_DIR"/run.tar.gz.tmp "$OUT_DIR"/run.tar.gz.part-*
}
trap cleanup EXIT
# list_files: what is packed of $PARENT/$NAME, into $LIST.
list_files() {
  ( cd "$PARENT"
    find "$NAME" -path "$NAME/checkpoints" -prune -o ! -name .lock -print
    echo "$NAME/checkpoints"
    find "$NAME/checkpoints/$NEWEST"
    [[ -f $NAME/checkpoints/best.json ]] && echo "$NAME/checkpoints/best.json" || true ) > "$LIST"
}
list_files
mkdir -p "$OUT_DIR"
rm -f "$OUT_DIR"/run.tar.gz "$OUT_DIR"/run.tar.gz.part-*
if (( STRIP )); then  # the checkpoint's files change names when written again: listed anew
  STAGE=$(mktemp -d)
  tar -c --no-recursion -C "$PARENT" -T "$LIST" | tar -x -C "$STAGE" \
    || { echo "pack_run.sh: copying $DIR to $STAGE failed (above)" >&2; exit 2; }
  "${PYTHON:-python3}" "$(dirname "$0")/strip_run.py" --run="$STAGE/$NAME" \
    || { echo "pack_run.sh: the checkpoint of $DIR could not be stripped (above)" >&2; exit 2; }
  PARENT=$STAGE
  list_files
fi
tar -czf "$OUT_DIR/run.tar.gz.tmp" --no-recursion -C "$PARENT" -T "$LIST" \
  || { echo "pack_run.sh: packing $DIR failed (above)" >&2; exit 2; }
mv "$OUT_DIR/run.tar.gz.tmp" "$OUT_DIR/run.tar.gz"
BYTES=$(stat -c %s "$OUT_DIR/run.tar.gz")
if (( BYTES > MAX )); then
  echo "pack_run.sh: $DIR packs into $BYTES bytes, more than MAX_BYTES=${MAX_BYTES:-60M} (a device call brings back 64 MiB in all): fewer seeds per run" >&2
  exit 2
fi
if (( BYTES > PART_BYTES )); then
  split -b "$PART" -d "$OUT_DIR/run.tar.gz" "$OUT_DIR/run.tar.gz.part-" \
    || { echo "pack_run.sh: splitting the pack of $DIR failed (above)" >&2; exit 2; }
  rm "$OUT_DIR/run.tar.gz"
fi
PACKED=1
echo "packed $DIR (checkpoint $NEWEST$( (( STRIP )) && echo ", stripped")) into $OUT_DIR: $BYTES bytes in $(ls "$OUT_DIR" | grep -c '^run\.tar\.gz') file(s)"

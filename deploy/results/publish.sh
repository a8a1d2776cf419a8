#!/usr/bin/env bash
# Lays out a results folder that `coordctl verify` can check:
#
#   deploy/results/publish.sh OUT [FILE.toml ...] [FILE.db ...] [FILE.parquet ...]
#
# - each campaign file (.toml) is copied to OUT/campaigns/ (the jobs `verify` recomputes);
# - each database (.db) is exported into OUT/data/ as the results archive
#   (NAME-results.parquet, every result whole: the report's source) and the tables people
#   read (NAME-sweep.parquet, NAME-training.parquet, ... for the phases it holds);
# - each table (.parquet) already in OUT is a source as it is (the paper's training parts);
# - the report is written from those sources alone, into OUT (report.md, report.json,
#   figures/, the figures folder emptied first), and OUT/MANIFEST lists every file's
#   SHA-256.
#
# COORDCTL names the binary (default: target/release/coordctl).
set -euo pipefail
out=${1:?usage: publish.sh OUT [FILE.toml ...] [FILE.db ...] [FILE.parquet ...]}
shift
coordctl=${COORDCTL:-target/release/coordctl}
mkdir -p "$out/campaigns" "$out/data"
sources=()
for f in "$@"; do
  case "$f" in
    *.toml) cp "$f" "$out/campaigns/" ;;
    *.db)
      name=$(basename "$f" .db)
      "$coordctl" export --db "$f" --what results --format parquet --out "$out/data/$name-results.parquet"
      sources+=(--merge "$out/data/$name-results.parquet")
      for what in sweep training coopt dtw general-sweep general-training general-coopt; do
        tmp="$out/data/.$name-$what.parquet"
        "$coordctl" export --db "$f" --what "$what" --format parquet --out "$tmp" 2> "$tmp.log"
        # A table of a phase the database does not hold has no rows: left out.
        if grep -q "^wrote 0 rows" "$tmp.log"; then rm -f "$tmp"; else mv "$tmp" "$out/data/$name-$what.parquet"; fi
        rm -f "$tmp.log"
      done
      ;;
    *.parquet) sources+=(--merge "$f") ;;
    *) echo "publish.sh: $f is neither a campaign file, a database nor a table" >&2; exit 2 ;;
  esac
done
rm -rf "$out/figures"
"$coordctl" report "${sources[@]}" --out "$out"
rmdir "$out/data" 2>/dev/null || true
"$coordctl" manifest "$out"

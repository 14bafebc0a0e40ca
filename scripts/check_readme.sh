#!/usr/bin/env bash
# Run the README's commands in order on a fresh clone and check that each does what the
# README says. Slow (the whole pipeline, twice with an experiment): not part of `make test`.
#
#   scripts/check_readme.sh [SOURCE]      SOURCE: a path or URL to clone (default: this repo's HEAD)
#
# Environment:
#   KEEP=1            keep the clone (its path is printed)
#   SKIP_MAKE_TEST=1  skip `make test` (4 min)
#   SKIP_PIPELINE=1   skip `make run` and what needs its outputs (plots, summary, demo, the experiment)
#   SKIP_EXP=1        skip the experiment that reruns the pipeline (`dvc exp run -S sim.placements=8`)
#   VENV=PATH         use this existing virtual environment instead of `make`'s set-up (the clone's
#                     sources come first on PYTHONPATH; nothing is installed into it)
# Not run: `dvc exp run -S experiment=paper` (hours), `make bench`, `contactguard run` (a live stream).
# Exit status: the number of failed checks (0: every command did what the README says).
set -u
SOURCE=${1:-$(git -C "$(dirname "$0")/.." rev-parse --show-toplevel)}
WORK=$(mktemp -d "${TMPDIR:-/tmp}/check_readme.XXXXXX")
CLONE=$WORK/clone
FAILED=0
LOG=$WORK/log

step() { printf '\n== %s\n' "$*"; }
ok() { printf '   ok: %s\n' "$*"; }
fail() { printf '   FAILED: %s\n' "$*"; FAILED=$((FAILED + 1)); }
# run CMD...: echo it, keep its output in $LOG, return its status
run() { printf '   $ %s\n' "$*"; "$@" >"$LOG" 2>&1; local rc=$?; tail -n 3 "$LOG" | sed 's/^/     | /'; return $rc; }
expect_in_log() { if grep -qF -- "$1" "$LOG"; then ok "says: $1"; else fail "expected output containing: $1"; fi; }
clean_tree() {  # git status shows nothing a user should not commit
  local dirty; dirty=$(git status --porcelain)
  if [ -z "$dirty" ]; then ok "git status clean ($1)"; else fail "git status not clean ($1):"; printf '%s\n' "$dirty" | sed 's/^/     | /'; fi
}
reports_digest() { find reports -type f -not -path 'reports/timings/*' -print0 | sort -z | xargs -0 sha256sum | sha256sum; }

step "fresh clone of $SOURCE into $CLONE"
git clone --quiet "$SOURCE" "$CLONE" || { echo "cannot clone"; exit 99; }
cd "$CLONE" || exit 99

if [ -n "${VENV:-}" ]; then
  export PATH="$VENV/bin:$PATH" PYTHONPATH="$CLONE/src"
  MAKE_RUN=(bash -c 'dvc repro && contactguard summary')
else
  MAKE_RUN=(make run)
fi

if [ -z "${SKIP_MAKE_TEST:-}" ] && [ -z "${VENV:-}" ]; then
  step "make test"
  if run make test; then ok "the tests pass"; else fail "make test"; fi
fi
if [ -z "${VENV:-}" ]; then
  make setup >/dev/null 2>&1 || fail "make setup"
  # shellcheck disable=SC1091
  . .venv/bin/activate
fi

if [ -z "${SKIP_PIPELINE:-}" ]; then
  step "make run (the whole pipeline from nothing)"
  start=$(date +%s)
  if run "${MAKE_RUN[@]}"; then ok "make run in $(( $(date +%s) - start )) s"; else fail "make run"; fi
  expect_in_log "champion"
  clean_tree "after make run"
  if [ -n "$(git status --porcelain)" ]; then  # as the README says: commit dvc.lock with its reports
    git add -A && git -c user.name=check -c user.email=check@example.org commit -qm "make run" && echo "   (committed what make run changed, so that the experiment below has a baseline to go back to)"
  fi

fi

step "contactguard config check (params.yaml is conf/ composed)"
if run contactguard config check; then expect_in_log "params.yaml matches conf/"; else fail "config check on a fresh clone"; fi

step "a refused experiment: dvc exp run -S sim.placements=-1"
before=$(reports_digest)
if run dvc exp run -S sim.placements=-1; then fail "the refused value ran"; else ok "refused"; fi
expect_in_log "sim.placements"
expect_in_log "dvc exp run -S sim.placements="
[ "$(reports_digest)" = "$before" ] && ok "reports/ intact" || fail "reports/ changed by a refused run"
grep -q "placements: -1" params.yaml && ok "params.yaml keeps -1, as the README says" || fail "params.yaml no longer holds -1 (update the README)"
run git restore params.yaml && run contactguard config check && ok "git restore params.yaml: back to conf/" || fail "after git restore params.yaml"
clean_tree "after the refused experiment and git restore params.yaml"

step "a mistyped key: contactguard config check sim.placments=3"
if run contactguard config check sim.placments=3; then fail "the typo composed"; else expect_in_log "did you mean sim.placements?"; fi
step "contactguard config check sim.placements=8"
if run contactguard config check sim.placements=8; then expect_in_log "composes and validates"; else fail "a valid override refused"; fi

if [ -z "${SKIP_PIPELINE:-}" ]; then
  step "dvc plots show (offline, each figure once)"
  if run dvc plots show; then
    python - <<'PY' && ok "no script from the network, no figure twice" || fail "dvc_plots/index.html"
import re, sys
html = open("dvc_plots/index.html", encoding="utf-8").read()
srcs = re.findall(r"<script[^>]*\bsrc\s*=\s*['\"]([^'\"]+)", html)
ids = re.findall(r'<div id\s*=\s*"([^"]+)"', html)
imgs = re.findall(r'<img src\s*=\s*"([^"]+)"', html)
bad = [s for s in srcs if s.startswith(("http:", "https:", "//"))]
twice = {x for x in ids + imgs if (ids + imgs).count(x) > 1}
drawn_twice = [i for i in imgs if i.endswith(("_learning_curves.png", "roc.png"))]
print(f"     | {len(ids)} charts, {len(imgs)} images; remote scripts {bad}; twice {sorted(twice)}; {drawn_twice}")
sys.exit(1 if bad or twice or drawn_twice or not ids else 0)
PY
  else fail "dvc plots show"; fi
  clean_tree "after dvc plots show"

  step "contactguard summary, models, demo"
  run contactguard summary && ok "summary" || fail "contactguard summary"
  run contactguard models && ok "models" || fail "contactguard models"
  run contactguard demo && ok "demo" || fail "contactguard demo"

  if [ -z "${SKIP_EXP:-}" ]; then
    step "dvc exp run -S sim.placements=8, then back"
    if run dvc exp run -S sim.placements=8; then ok "experiment ran"; else fail "dvc exp run -S sim.placements=8"; fi
    if run contactguard config check; then fail "config check passed on an applied experiment"; else expect_in_log "experiment's params"; fi
    # its natural width (rich squeezes a table to COLUMNS, so give it room and measure)
    COLUMNS=1000 run dvc exp show --no-pager --only-changed --drop 'Created|models|(data|reports|src)/.*' \
      --keep '^(champion|winner|cv|bacc|fa_min|missed|p95_ms|\w+\.bacc)$'
    width=$(python -c "import sys; print(max(len(l.rstrip('\n')) for l in open(sys.argv[1], encoding='utf-8')))" "$LOG")
    [ "$width" -le 200 ] && ! grep -q '…' "$LOG" && ok "dvc exp show is $width characters wide" || fail "dvc exp show is $width characters wide"
    run bash -c 'git restore params.yaml dvc.lock reports/ && dvc checkout' && ok "went back" || fail "going back"
    run contactguard config check && ok "config check after going back" || fail "config check after going back"
    clean_tree "after going back"
  fi
fi

step "contactguard simulate --format csv --out DIR (two placements)"
run contactguard simulate --format csv --placements 2 --out "$WORK/csv" && [ -d "$WORK/csv" ] && ok "CSV sessions written" || fail "simulate --format csv"

step "make ui (the MLflow UI answers on 127.0.0.1:5000)"
if curl -fsS -o /dev/null http://127.0.0.1:5000/ 2>/dev/null; then
  echo "   skipped: something already listens on port 5000"
else
  if [ -n "${VENV:-}" ]; then
    setsid mlflow ui --backend-store-uri sqlite:///mlflow.db --host 127.0.0.1 --port 5000 >"$WORK/ui.log" 2>&1 &
  else
    setsid make ui >"$WORK/ui.log" 2>&1 &
  fi
  ui=$!
  for _ in $(seq 90); do curl -fsS -o /dev/null http://127.0.0.1:5000/ 2>/dev/null && break; sleep 1; done
  curl -fsS -o /dev/null http://127.0.0.1:5000/ && ok "UI up" || fail "make ui"
  kill -- -"$ui" 2>/dev/null  # its own process group (setsid): make and the server under it
fi

printf '\n%s failed check(s)\n' "$FAILED"
[ -n "${KEEP:-}" ] && echo "clone kept in $CLONE" || rm -rf "$WORK"
exit "$FAILED"

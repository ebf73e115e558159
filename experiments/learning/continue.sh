#!/usr/bin/env bash
# The learning study's remaining pieces, in the order that answers the most per hour.
# Every run resumes exactly from its checkpoint, so stop this at any point (Ctrl-C, or
# kill) and run it again: finished pieces are reused, a stopped one continues.
# Figures in the comments: this 2-core machine, both cores, ~1-2.5 h per 10k Ant
# evaluations. Usage:  experiments/learning/continue.sh [WORKERS]   (default 2)
# (BUDGET=tiny OUT=DIR runs the same sequence as a smoke test: tests/test_learning.py.)
set -euo pipefail
# The same BLAS and numpy kernels on AVX2 and AVX-512 machines, so the runs continue bit
# for bit alike on either (docs/reproducibility.md); only where the CPU can run them.
if grep -qw avx2 /proc/cpuinfo 2>/dev/null && grep -qw fma /proc/cpuinfo; then
  export OPENBLAS_CORETYPE=${OPENBLAS_CORETYPE:-Haswell}
  export NPY_DISABLE_CPU_FEATURES=${NPY_DISABLE_CPU_FEATURES:-X86_V4 AVX512_ICL AVX512_SPR}
fi
cd "$(dirname "$0")/../.."
command -v wnchl >/dev/null || PATH="$PWD/.venv/bin:$PATH"
W=${1:-2}
OUT=${OUT:-experiments/learning}
STUDY=(wnchl experiment learning --budget "${BUDGET:-study}" --workers "$W" --out "$OUT")
STUDY+=(--progress lines)

# 1. RQ2 at 10k with >= 5 runs a side (issue 11): ant-medium WNcHL M_w = 2 and NcHL,
#    both es1-reeval. --until keeps seed 0 of WNcHL (at 12k) where it is and brings the
#    other seeds to 10k only. ~3 x 1.8 h + 3 x 1.3 h.
"${STUDY[@]}" --stage transfer --arms es1-reeval --tasks ant-medium/wnchl2 --runs 5 --until 10000
"${STUDY[@]}" --stage screen --arms es1-reeval --runs 5
"${STUDY[@]}" --stage rq2

# 2. The goal's number (issue 11: NcHL >= 1000 within 25k): the ant-fast recipe,
#    es1-reeval, to 25k x 3 seeds, ahead of the screen's last arms (it leads the screen,
#    and is the RQ2 arm either way). ~3 x 20-35 min on a fast host.
"${STUDY[@]}" --stage confirm --arms es1-reeval

# 3. ES1 recommending its mean of the n best instead of its elite (the same search): at
#    25k the three es1-reeval runs' means scored 982 held-out against their elites' 825
#    (tools/es1_mean_vs_elite.py). The goal's best candidate, to 25k x 3 seeds.
"${STUDY[@]}" --stage confirm --arms es1-reeval-mean

# 3b. The screen's arms, 2 seeds each at 10k: all done but es1-raw (the paper's ES1 on
#    raw observations, the tanh-against-raw comparison for ES1; ~2 x 12 min on the
#    AVX-512 host of 2026-12-24), which can
#    change the screen's two best, so it comes before their confirm.
"${STUDY[@]}" --stage screen

# 4. Confirm: the screen's two best arms to 25k x 3 seeds (es1-reeval seed 0 is at 14.3k).
"${STUDY[@]}" --stage confirm

# 4b. The recipe with a σ schedule (0.35 -> 0.1 over 25k): the recipe's curves swing
#    between marks where every episode walks and marks where a few fall; a smaller late
#    step should keep its mean on a walker. Before transfer, as it may be the winner.
#    ~3 x 55 min.
"${STUDY[@]}" --stage confirm --arms es1-reeval-mean-decay

# 5a. The goal's candidate (docs/results.md, "Picking the final solution"), ahead of
#    transfer: two searches of 12 500 evaluations, the better kept by 10 validation
#    episodes (24 980 in all; the runs of seeds 2s and 2s+1 are the searches of
#    `wnchl train --recipe ant-fast-pair --seed s`). Done 2026-12-25 (6 x 20-30 min):
#    1031 ± 215 over 3 portfolios, 1068 ± 219 over the 15 pairs. 5c adds seeds 6-11.
P=$OUT/portfolio/ant-fast-12500
PORT=(--recipe ant-fast --max-evals 12500)
[ "${BUDGET:-study}" = tiny ] && PORT=(--recipe ant-fast --max-evals 16 --pop 4 --parents 1
  --test-every 8 --test-episodes 2 --max-steps 20)
portfolio_runs() {  # seeds "$@" to 12 500 (resumed where stopped), then every pair
  for s in "$@"; do
    if [ -f "$P/seed$s/checkpoint.npz" ]; then
      wnchl train --resume "$P/seed$s" --workers "$W" --progress lines
    else
      wnchl train "${PORT[@]}" --seed "$s" --workers "$W" --out "$P/seed$s" --progress lines
    fi
  done
  python tools/selection_from_marks.py "$OUT/portfolio" --validate "${PORT[3]}" --episodes 10 \
    --workers "$W" --json "$OUT/portfolio/best_of_two.json" \
    --plot "$OUT/portfolio/best_of_two.png" > "$OUT/portfolio/best_of_two.md"
}
portfolio_runs 0 1 2 3 4 5

# 5c. More portfolios for the goal's figure (3 so far, one of them below 1000),
#    ahead of transfer since the goal is the issue's number. ~6 x 20-30 min. Seeds 6-9
#    first (done 2026-12-25); seeds 10 and 11 after the race (5e), which measures the
#    candidate the first eight runs point to.
[ "${BUDGET:-study}" = tiny ] || portfolio_runs 6 7 8 9

# 5e. The race (wnchl train --recipe ant-fast-race: four searches to 4 000, the best on
#    validation continued to 12 960; 25 000 in all), estimated at 1002 ± 200 from the ten
#    portfolio runs' marks against 945 ± 269 for the pairs. Portfolio seeds 0-2 (their
#    searches retrace the study runs of seeds 0-11 to 4 000). ~3 x 45 min. Seeds 0 and 1
#    done 2026-12-25 (46 and 47 min): 1043.6 ± 48.7 and 1078.3 ± 233.5 held-out; seed 2
#    (session 21) 1227.1 ± 358.8.
R=$OUT/portfolio/ant-fast-race
for s in 0 1 2; do
  [ "${BUDGET:-study}" = tiny ] && break
  if [ -f "$R/seed$s/portfolio.json" ]; then
    wnchl train --resume "$R/seed$s" --workers "$W" --progress lines
  else
    wnchl train --recipe ant-fast-race --seed "$s" --workers "$W" --out "$R/seed$s" \
      --progress lines
  fi
done
[ "${BUDGET:-study}" = tiny ] || wnchl plot "$R"/seed* --out "$R/races.png" \
  || echo "note: no race figure (wnchl plot needs matplotlib)"

# 5f. The goal's second half with the goal's own recipe: the race on ant-medium WNcHL
#    M_w = 2 (the same seeds as 5e, so race seed s of WNcHL stands beside race seed s of
#    NcHL). Added 2026-12-25 ahead of 5c/5d: a race costs what one 25 000 run costs and
#    gives the ratio "trained the same way" directly. ~3 x 45 min.
R=$OUT/portfolio/ant-fast-race-wnchl2
for s in 0 1 2; do
  [ "${BUDGET:-study}" = tiny ] && break
  if [ -f "$R/seed$s/portfolio.json" ]; then
    wnchl train --resume "$R/seed$s" --workers "$W" --progress lines
  else
    wnchl train --recipe ant-fast-race --model wnchl --mw 2 --seed "$s" --workers "$W" \
      --out "$R/seed$s" --progress lines
  fi
done
if [ "${BUDGET:-study}" != tiny ]; then
  python tools/race_ratio.py "$OUT/portfolio/ant-fast-race" "$R" > "$OUT/portfolio/race_ratio.md"
  wnchl plot "$R"/seed* --out "$R/races.png" \
    || echo "note: no race figure (wnchl plot needs matplotlib)"
fi

# 5c, continued: the fifth portfolio (seeds 10 and 11).
[ "${BUDGET:-study}" = tiny ] || portfolio_runs 10 11

# 5d. The goal's second half (WNcHL M_w = 2 trained the same way keeps >= 0.83 of
#    NcHL's score): the same searches and pairs on ant-medium WNcHL M_w = 2, seeds 0-5
#    (the ratio of the two rows' portfolio columns). ~6 x 25-35 min.
if [ "${BUDGET:-study}" != tiny ]; then
  P=$OUT/portfolio/ant-fast-wnchl2-12500
  PORT=(--recipe ant-fast --max-evals 12500 --model wnchl --mw 2)
  portfolio_runs 0 1 2 3 4 5
fi

# 5. Transfer: the confirm winner on ant-high, both WNcHL M_w = 2 nets (3 seeds to 25k) and
#    the two VSR presets (3 seeds to 5k); then RQ2 over everything on disk. Seed by
#    seed, so every target has a first figure after ~4 h rather than ant-high's three
#    seeds alone: --runs N trains seeds 0..N-1 and reuses the finished ones.
"${STUDY[@]}" --stage transfer --runs 1

"${STUDY[@]}" --stage transfer --runs 2
"${STUDY[@]}" --stage transfer
"${STUDY[@]}" --stage rq2

# 6. RQ2 at 25k with >= 5 runs a side (issue 11): the confirm winner's seeds 3 and 4 on
#    ant-medium NcHL and on its WNcHL M_w = 2. ~4 x 55 min.
"${STUDY[@]}" --stage confirm --arms winner --runs 5
"${STUDY[@]}" --stage transfer --arms winner --tasks ant-medium --runs 5
"${STUDY[@]}" --stage rq2

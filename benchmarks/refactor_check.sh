#!/bin/bash
# Does a change leave behaviour unchanged? Short runs of twelve preset families, trained from two source trees
# (e.g. two git worktrees: the commit before and the commit after), compared by same_run_check.py (episodes.csv,
# scalars.csv) and by every tensor and value of the final checkpoint (wall-clock fields aside).
#
#   git worktree add ../before <commit>; bash benchmarks/refactor_check.sh ../before . /tmp/refactor-check
#
# Each tree runs with PYTHONPATH=<tree>/src in this checkout's .venv (or $PY); ~3 min per tree on one core.
set -u
BEFORE=$(realpath "$1"); AFTER=$(realpath "$2"); OUT=$3
HERE=$(cd "$(dirname "$0")/.." && pwd); PY=${PY:-$HERE/.venv/bin/python}
T="--set threads=1 --set eval_every=150 --set eval_episodes=2 --set checkpoint_every=100000"
FAST="--set learning_starts=40 --set alpha_min=0.97 --set bce_rollout_transitions=120 --set bce_steps=30"
RUNS=(
  "sac-rays|--preset corridor-rays-random-sac --steps 600"
  "ssoc-rays|--preset corridor-rays-random --steps 900 $FAST --set max_options=3"
  "anchored-rays|--preset corridor-rays-random-anchored --steps 900 $FAST --set max_options=3 --set refit_check_episodes=2"
  "hard-4|--preset corridor-rays-hard-4 --steps 900 $FAST"
  "top-down|--preset corridor-rays-random --steps 900 $FAST --set ssoc_selection=top_down --set earlier_beta_td=true"
  "noplus|--preset corridor-rays-hard-4-no-plus-one --steps 700 $FAST"
  "soc-rays|--preset corridor-rays-hard-soc --steps 500"
  "her-rays|--preset corridor-instruction-rays-her --steps 500"
  "ssoc-pix|--preset corridor --steps 260 $FAST --set max_options=2 --set learning_starts=30"
  "anchored-pix|--preset corridor-anchored --steps 260 $FAST --set max_options=2 --set learning_starts=30 --set refit_check_episodes=1"
  "rr-ram|--preset riverraid-ram --steps 700 $FAST"
  "critic-enc|--preset corridor-rays-random --steps 700 $FAST --set beta_encoder=critic"
)
for side in before after; do
  tree=$BEFORE; [ $side = after ] && tree=$AFTER
  for entry in "${RUNS[@]}"; do
    name=${entry%%|*}; args=${entry#*|}
    [ -f "$OUT/$side/$name/summary.json" ] && continue
    mkdir -p "$OUT/$side"
    PYTHONPATH=$tree/src OMP_NUM_THREADS=1 $PY -c 'import sys; from ssoc.cli import main; sys.exit(main())' \
      train $args $T --seed 3 --no-progress --out "$OUT/$side/$name" > "$OUT/$side/$name.log" 2>&1 || echo "FAILED $side $name"
  done
done
status=0
for entry in "${RUNS[@]}"; do
  name=${entry%%|*}
  logs=$(PYTHONPATH=$AFTER/src $PY "$HERE/benchmarks/same_run_check.py" "$OUT/before/$name" "$OUT/after/$name" 2>&1 | tail -1)
  ckpt=$(PYTHONPATH=$AFTER/src $PY - "$OUT/before/$name/checkpoint.pt" "$OUT/after/$name/checkpoint.pt" <<'PYEOF'
import json, sys, torch
def flat(x, p=""):
    if isinstance(x, dict):
        for k, v in x.items():
            yield from flat(v, f"{p}/{k}")
    elif isinstance(x, list | tuple):
        for i, v in enumerate(x):
            yield from flat(v, f"{p}[{i}]")
    else:
        yield p, x
def clean(k, v):  # option stats and history are JSON strings holding wall-clock seconds
    if isinstance(v, str) and (k.endswith("/stats") or k.endswith("/history")):
        o = json.loads(v)
        drop = lambda d: {a: b for a, b in d.items() if a != "train_seconds"}
        return json.dumps([drop(d) for d in o] if isinstance(o, list) else drop(o), sort_keys=True)
    return v
a, b = (dict(flat(torch.load(f, weights_only=True, map_location="cpu"))) for f in sys.argv[1:3])
skip = ("elapsed", "wall", "time", "git")
bad = [k for k in a.keys() | b.keys() if not any(s in k for s in skip) and (
    k not in a or k not in b or (torch.equal(a[k], b[k]) if torch.is_tensor(a[k]) else clean(k, a[k]) == clean(k, b[k])) is False)]
print("checkpoint identical" if not bad else f"checkpoint differs at {sorted(bad)[:3]}")
PYEOF
)
  echo "$name: $logs; $ckpt"
  [[ "$logs" == "same run" && "$ckpt" == "checkpoint identical" ]] || status=1
done
exit $status

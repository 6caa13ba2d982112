#!/bin/bash
# Exploratory probe of the morphology families (not a verdict): each edit on top of the paper's hand, MPPI at the
# study preset's settings, every set10 object (the search set, not held out) with seed 0. Run from this directory
# with DEXCO pointing at a dexco binary; each design's JSON is `dexco evaluate`'s output.
DEXCO=${DEXCO:-dexco}
for d in paper five three radius wide oppose thumblong splay proxlong; do
  [ -f $d.json ] && continue
  "$DEXCO" evaluate --design $d.toml --objects set10 --episodes 1 --seed 0 \
    --set mppi.samples=16 --set mppi.horizon=40 --set mppi.knots=6 --set episode.steps=200 --out $d.json
done

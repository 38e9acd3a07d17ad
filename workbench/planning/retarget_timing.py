"""How much slower than demonstrated a retargeted scoop is played: constants only, so that the command line and the
generation's configuration read them without importing the planners (`workbench.planning.retarget` uses them)."""

# The demonstrated time law is played this much slower: at its own speed the open-loop replay flung barley
# out of the bowl and the cup (the demo's demonstrations, same cells: grid_3_6 green/low 4 -> 11 grains,
# s1 green/low 8 -> 14, s4 yellow/low 7 -> 10, s2 green/high 32 -> 36), and at 1.25x the grains packed in
# a full cup still burst out as it rose in 5 of the full-grid comparison's first 76 retarget (then 'mixed')
# runs (1-4 grains kept, ~50 spilled); at 1.75x (the closing hold left out) those 76 all succeeded, 25.7 grains a scoop
# against 20.8, and the whole grid 321/321 (docs/execution.md, "The full-grid comparison").
SLOWDOWN = 1.75
MAX_STRETCH = 2.5  # ... and at most this much slower where the joint limits need more

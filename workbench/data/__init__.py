"""Making datasets in the cell: demonstration collection and the planned augmentation set.

The episode format itself (spec, reader, writer, validation) is the leaf package `learners.episodes`.

    collection    the paper's experiments 1 and 2 as collection plans, run in parallel and resumable
    plan_dataset  planned scoops over the grid (the paper's experiment 3), resumable, local or Ray
"""

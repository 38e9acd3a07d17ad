"""Rollouts above execution: comparisons over positions, the paper's Table I, the demo.

    evaluation  cases (policy x position x trial), parallel and resumable runs, report and heatmap
    paper       the paper's experiments 1-3 and Table I
    demo        `workbench demo`: the main job, end to end in minutes
"""

"""Planning glue between the cell and `planners/`: the collision world, spoon IK and the scoop primitive.

    collision  a DIRECT PyBullet world of its own for collision checks (the planner's copy of the cell)
    ik         damped least-squares IK for the spoon's tool frame
    scoop      `ScoopPlanner`: approach, dip, drag, level and lift, planned with OMPL and timed by TOPP-RA
"""

"""The simulation: the cell (two UR5 arms, table, bowl, barley, Kinect) in a PyBullet world of its own.

    geometry   every dimension (bowls, spoon, table, grains) and the UR5's DH parameters
    layout     where things stand: arm bases, the 7 named positions, the 10x10 grid, position names
               and the `CellConfig` placement of each (`position_cell`)
    assets     the one place that resolves `urdf/`
    arm        one UR5: joints, servo commands, the wrist F/T sensor, the tool frame
    barley     grains poured into the bowl and settled
    camera     the Kinect above the slave and its 130x130 RGB-D crop
    cell       `CellConfig` and `ScoopCell`: the built world
    settled_cache  settled barley saved once and restored (opt-in: WORKBENCH_SETTLED_CACHE)
    outcome    lift, hold and count the grains in the spoon
    render     a third-person overview of the cell
    servo      the joint-target servo: a prediction period's interpolated, speed-limited control ticks
    gui        the PyBullet window's loop
    asset_builder  a tool (trimesh): regenerates `urdf/` from `geometry`

Only this package touches a PyBullet client (tests/test_sim_boundary.py; the planner's own
collision world in workbench/planning/ is the one exception).
"""

"""Barley: granular grains poured into the bowl and settled.

Each grain is a sphere of radius 5 mm (pearl barley is 4-6 mm) and 0.45 g, drawn as a 20-face
icosahedron. Volumes: `high` = 320 grains (about 3.5 cm deep in either bowl, so the spoon's 1.8 cm
cup dips fully into them), `low` = 160 grains (about half). Grains are created in one batch with
maximal coordinates and allowed to sleep once at rest: both cut the cost of a step severalfold.
"""

from __future__ import annotations

import math

import numpy as np

from workbench.sim.assets import asset_path
from workbench.sim.geometry import GRAIN_RADIUS, BowlShape

GRAIN_COUNTS = {"high": 320, "low": 160}
GRAIN_MASS = 0.00045  # kg
GRAIN_FRICTION = 0.6
# No rolling friction: it adds three constraint rows per contact (1.3x slower) and measured no better
# at keeping grains in the spoon.
GRAIN_ROLLING_FRICTION = 0.0
GRAIN_RGBA = (0.86, 0.76, 0.52, 1.0)


def pour_positions(shape: BowlShape, bowl_xy: tuple[float, float], count: int,
                   rng: np.random.Generator) -> np.ndarray:
    """Starting centres (count, 3) on a jittered hexagonal lattice filling the bowl from its floor up."""
    r = GRAIN_RADIUS
    spacing = 2.15 * r
    positions: list[tuple[float, float, float]] = []
    z = shape.floor + r + 0.001
    layer = 0
    while len(positions) < count:
        # The free radius at this height: the wall flares from bottom_radius to top_radius.
        frac = min(max((z - shape.floor) / shape.depth, 0.0), 1.0)
        radius = shape.bottom_radius + frac * (shape.top_radius - shape.bottom_radius) - 1.3 * r
        offset = (layer % 2) * spacing / 2
        n = int(radius // spacing)
        for ix in range(-n, n + 1):
            for iy in range(-n, n + 1):
                x = ix * spacing + offset
                y = iy * spacing * math.sqrt(3) / 2 + offset
                if x * x + y * y <= radius * radius and len(positions) < count:
                    positions.append((x, y, z))
        z += spacing
        layer += 1
    pts = np.array(positions)
    pts[:, :2] += rng.uniform(-0.15 * r, 0.15 * r, size=(len(pts), 2))
    pts[:, :2] += np.asarray(bowl_xy)
    return pts


def create_grains(client, positions: np.ndarray, maximal_coordinates: bool = True,
                  sleeping: bool = True) -> list[int]:
    """Create all grains in one batch; returns their body ids."""
    collision = client.createCollisionShape(client.GEOM_SPHERE, radius=GRAIN_RADIUS)
    visual = client.createVisualShape(client.GEOM_MESH, fileName=asset_path("meshes/grain.obj"),
                                      rgbaColor=GRAIN_RGBA)
    ids = client.createMultiBody(
        baseMass=GRAIN_MASS, baseCollisionShapeIndex=collision, baseVisualShapeIndex=visual,
        batchPositions=positions.tolist(), useMaximalCoordinates=maximal_coordinates,
    )
    ids = list(ids) if isinstance(ids, (list, tuple)) else [ids]
    activation = client.ACTIVATION_STATE_ENABLE_SLEEPING if sleeping else client.ACTIVATION_STATE_DISABLE_SLEEPING
    for body in ids:
        client.changeDynamics(body, -1, lateralFriction=GRAIN_FRICTION, rollingFriction=GRAIN_ROLLING_FRICTION,
                              spinningFriction=GRAIN_ROLLING_FRICTION, restitution=0.0, activationState=activation)
    return ids


# Bullet's collision filter groups (btBroadphaseProxy): what a dynamic and a static body get when created.
_DEFAULT_GROUP, _STATIC_GROUP, _ALL_GROUPS = 1, 2, -1


class GrainFreezer:
    """Holds the grains the spoon cannot reach static: `update(boxes)` with the spoon as oriented boxes
    (`UR5Arm.spoon_boxes`) makes every grain farther than `radius` from them static (mass 0, at rest where
    it lies) and gives the nearer ones back their mass. Static grains cost the solver nothing; a released
    grain starts at rest, as it was when frozen. `active` is set once the barley has settled
    (`ScoopCell.settle`): holding grains still creeping while the pile settles leaves it 0.2-0.3 mm looser
    (mean grain height, 6 seeds), so the settling itself stays fully dynamic."""

    def __init__(self, client, ids: list[int], radius: float):
        self.client, self.ids, self.radius = client, list(ids), float(radius)
        self.frozen = np.zeros(len(self.ids), dtype=bool)
        self.positions = np.zeros((len(self.ids), 3))  # kept for frozen grains: a static body does not move
        self.active = False

    def update(self, boxes) -> None:
        """`boxes`: the spoon as oriented boxes (centre, rotation, half extents), as `UR5Arm.spoon_boxes`."""
        moving = np.flatnonzero(~self.frozen)
        self.positions[moving] = grain_positions(self.client, [self.ids[k] for k in moving])
        far = distance_to_boxes(self.positions, boxes) > self.radius
        c = self.client
        for k in np.flatnonzero(far & ~self.frozen):
            c.resetBaseVelocity(self.ids[k], [0, 0, 0], [0, 0, 0])
            c.changeDynamics(self.ids[k], -1, mass=0.0)
            # In Bullet's static group, as a body built static is: two held grains then make no contact
            # pair (10x cheaper steps with the whole pile held: 0.08 ms against 0.9 ms).
            c.setCollisionFilterGroupMask(self.ids[k], -1, _STATIC_GROUP, _ALL_GROUPS ^ _STATIC_GROUP)
        for k in np.flatnonzero(~far & self.frozen):
            c.setCollisionFilterGroupMask(self.ids[k], -1, _DEFAULT_GROUP, _ALL_GROUPS)
            c.changeDynamics(self.ids[k], -1, mass=GRAIN_MASS)
        self.frozen = far


def distance_to_boxes(points: np.ndarray, boxes) -> np.ndarray:
    """Distance (N,) from each point (N, 3) to the nearest of `boxes` [(centre, rotation, half extents)],
    0 inside one."""
    gaps = []
    for centre, R, half in boxes:
        local = (points - centre) @ R  # the points in the box's frame
        gaps.append(np.linalg.norm(np.maximum(np.abs(local) - half, 0.0), axis=1))
    return np.min(gaps, axis=0)


def grain_positions(client, ids: list[int]) -> np.ndarray:
    """Current grain centres (N, 3), metres."""
    pose = client.getBasePositionAndOrientation  # once: BulletClient builds a new partial on every attribute access
    return np.array([pose(b)[0] for b in ids]).reshape(-1, 3)


def grain_speeds(client, ids: list[int]) -> np.ndarray:
    return np.array([np.linalg.norm(client.getBaseVelocity(b)[0]) for b in ids])

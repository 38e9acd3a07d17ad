"""Generate every asset under `urdf/`: the UR5 arms, the spoon, the two bowls, the table, a grain.

A tool: run `python -m workbench.sim.asset_builder` to regenerate (trimesh: the `[assets]` extra); the
generated files are committed, so this only runs when a shape changes. Meshes come from trimesh and are used
for visuals; collision shapes are compounds of convex primitives, because PyBullet only collides concave
triangle meshes on static bodies, and the spoon moves.

The UR5 follows Universal Robots' published DH parameters (CB3) exactly: every joint's URDF origin is
the constant part `Tz(d) Tx(a) Rx(alpha)` of the previous DH row, so the URDF's forward kinematics is
the DH forward kinematics (tested in tests/workbench/test_arm.py).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

try:
    import trimesh
except ImportError as err:  # the one module that needs it; installing the workbench does not bring it
    raise SystemExit("the asset builder needs trimesh: pip install -e \".[assets]\" (the generated urdf/ is "
                     "committed, so only a change of shape needs this)") from err

from workbench.sim.assets import URDF_DIR
from workbench.sim.geometry import (
    BOWL_MASS,
    BOWLS,
    FT_SENSOR_MASS,
    FT_SENSOR_THICKNESS,
    GRAIN_RADIUS,
    SPOON_CUP_DEPTH,
    SPOON_CUP_HALF_LENGTH,
    SPOON_CUP_HALF_WIDTH,
    SPOON_HANDLE_LENGTH,
    SPOON_HANDLE_SECTION,
    SPOON_MASS,
    SPOON_WALL,
    TABLE_HEIGHT,
    TABLE_SIZE,
    UR5_BASE_MASS,
    UR5_DH_A,
    UR5_DH_ALPHA,
    UR5_DH_D,
    UR5_EFFORT,
    UR5_JOINT_NAMES,
    UR5_LIMIT_LOWER,
    UR5_LIMIT_UPPER,
    UR5_LINK_MASSES,
    UR5_MAX_VELOCITY,
    BowlShape,
)


# --- small URDF writers --------------------------------------------------------------------------
def _origin(xyz=(0, 0, 0), rpy=(0, 0, 0)) -> str:
    return f'<origin xyz="{xyz[0]:.6g} {xyz[1]:.6g} {xyz[2]:.6g}" rpy="{rpy[0]:.6g} {rpy[1]:.6g} {rpy[2]:.6g}"/>'


def _geometry(kind: str, **p) -> str:
    if kind == "cylinder":
        return f'<geometry><cylinder radius="{p["radius"]:.6g}" length="{p["length"]:.6g}"/></geometry>'
    if kind == "box":
        s = p["size"]
        return f'<geometry><box size="{s[0]:.6g} {s[1]:.6g} {s[2]:.6g}"/></geometry>'
    if kind == "mesh":
        return f'<geometry><mesh filename="{p["filename"]}" scale="1 1 1"/></geometry>'
    raise ValueError(kind)


def _visual(geom: str, origin: str, rgba) -> str:
    color = " ".join(f"{c:.3g}" for c in rgba)
    return f'<visual>{origin}{geom}<material name="c{color}"><color rgba="{color}"/></material></visual>'


def _collision(geom: str, origin: str) -> str:
    return f"<collision>{origin}{geom}</collision>"


def _inertial(mass: float, com=(0, 0, 0), diag=(1e-4, 1e-4, 1e-4)) -> str:
    return (f"<inertial>{_origin(com)}<mass value=\"{mass:.6g}\"/>"
            f'<inertia ixx="{diag[0]:.6g}" ixy="0" ixz="0" iyy="{diag[1]:.6g}" iyz="0" izz="{diag[2]:.6g}"/>'
            "</inertial>")


def _cylinder_inertia(mass: float, radius: float, length: float, axis: str) -> tuple[float, float, float]:
    along = 0.5 * mass * radius**2
    across = mass * (3 * radius**2 + length**2) / 12
    return {"x": (along, across, across), "y": (across, along, across), "z": (across, across, along)}[axis]


def _link(name: str, parts: list[str], inertial: str = "") -> str:
    return f'<link name="{name}">{inertial}{"".join(parts)}</link>'


def _fixed_joint(name: str, parent: str, child: str, origin: str) -> str:
    return f'<joint name="{name}" type="fixed"><parent link="{parent}"/><child link="{child}"/>{origin}</joint>'


# --- the arm -------------------------------------------------------------------------------------
ARM_GREY = (0.72, 0.74, 0.78, 1.0)
ARM_BLUE = (0.25, 0.45, 0.75, 1.0)

# Per link: (cylinders (radius, length, centre xyz, axis), mass-centre) in that link's DH frame.
# The DH model folds UR5's lateral offsets (shoulder 0.136, elbow -0.120) into d4; the tubes are drawn
# at those offsets along the joint axes, so the geometry sits where the real arm's does.
_ARM_LINK_CYLINDERS = (
    [(0.060, 0.10, (0, 0, 0.045), "z")],
    [(0.060, 0.15, (0, 0, 0.065), "z"), (0.045, 0.42, (-0.2125, 0, 0.136), "x"), (0.050, 0.12, (-0.425, 0, 0.08), "z")],
    [(0.038, 0.39, (-0.196, 0, 0.016), "x"), (0.040, 0.12, (-0.39225, 0, 0.05), "z")],
    [(0.040, 0.11, (0, 0, 0.07), "z")],
    [(0.040, 0.10, (0, 0, 0.045), "z")],
    [(0.038, 0.05, (0, 0, 0.057), "z")],
)


def _cylinder_parts(cylinders, rgba) -> tuple[list[str], tuple[float, float, float]]:
    parts = []
    for radius, length, centre, axis in cylinders:
        rpy = {"x": (0, math.pi / 2, 0), "y": (math.pi / 2, 0, 0), "z": (0, 0, 0)}[axis]
        geom = _geometry("cylinder", radius=radius, length=length)
        parts.append(_visual(geom, _origin(centre, rpy), rgba))
        parts.append(_collision(geom, _origin(centre, rpy)))
    big = max(cylinders, key=lambda c: c[0] ** 2 * c[1])
    return parts, big


def arm_urdf(role: str) -> str:
    """The UR5 with a wrist F/T sensor; `role` 'slave' carries the spoon, 'master' a handle."""
    out = [f'<?xml version="1.0"?>\n<robot name="ur5_{role}">']
    base_geom = _geometry("cylinder", radius=0.075, length=0.05)
    out.append(_link("base_link", [_visual(base_geom, _origin((0, 0, 0.025)), ARM_GREY),
                                   _collision(base_geom, _origin((0, 0, 0.025)))],
                     _inertial(UR5_BASE_MASS, (0, 0, 0.025), _cylinder_inertia(UR5_BASE_MASS, 0.075, 0.05, "z"))))
    parent = "base_link"
    joint_origin = _origin()
    for i, name in enumerate(UR5_JOINT_NAMES):
        link = f"{name}_link"
        rgba = ARM_BLUE if i in (0, 3, 5) else ARM_GREY
        parts, (r, length, centre, axis) = _cylinder_parts(_ARM_LINK_CYLINDERS[i], rgba)
        mass = UR5_LINK_MASSES[i]
        out.append(_link(link, parts, _inertial(mass, centre, _cylinder_inertia(mass, r, length, axis))))
        out.append(
            f'<joint name="{name}_joint" type="revolute"><parent link="{parent}"/><child link="{link}"/>'
            f'{joint_origin}<axis xyz="0 0 1"/>'
            f'<limit lower="{UR5_LIMIT_LOWER[i]:.6g}" upper="{UR5_LIMIT_UPPER[i]:.6g}" '
            f'effort="{UR5_EFFORT[i]:.6g}" velocity="{UR5_MAX_VELOCITY:.6g}"/>'
            f'<dynamics damping="0.5" friction="0.0"/></joint>'
        )
        d, a, alpha = UR5_DH_D[i], UR5_DH_A[i], UR5_DH_ALPHA[i]
        # Next joint's origin: the constant part of this DH row, Tz(d) Tx(a) Rx(alpha).
        joint_origin = _origin((a, 0, d), (alpha, 0, 0))
        parent = link

    # Wrist F/T sensor: the fixed joint `ft_joint` carries PyBullet's joint force-torque sensor.
    ft_geom = _geometry("cylinder", radius=0.036, length=FT_SENSOR_THICKNESS)
    ft_centre = (0, 0, FT_SENSOR_THICKNESS / 2)
    out.append(_link("ft_sensor_link", [_visual(ft_geom, _origin(ft_centre), (0.15, 0.15, 0.15, 1)),
                                        _collision(ft_geom, _origin(ft_centre))],
                     _inertial(FT_SENSOR_MASS, ft_centre,
                               _cylinder_inertia(FT_SENSOR_MASS, 0.036, FT_SENSOR_THICKNESS, "z"))))
    out.append(_fixed_joint("ft_joint", parent, "ft_sensor_link", joint_origin))
    tool_origin = _origin((0, 0, FT_SENSOR_THICKNESS))
    if role == "slave":
        out.extend(_spoon_links(tool_origin))
    else:
        out.extend(_handle_links(tool_origin))
    out.append("</robot>\n")
    return "\n".join(out)


def _handle_links(tool_origin: str) -> list[str]:
    """The master's handle. Its `tcp_link` sits where the slave's spoon head is (a virtual point), so
    the same joint angles put both TCP frames in the same place relative to their bases."""
    geom = _geometry("cylinder", radius=0.02, length=0.08)
    head_xyz, head_rpy = spoon_head_offset()
    return [
        _link("tool_link", [_visual(geom, _origin((0, 0, 0.04)), (0.1, 0.1, 0.1, 1)),
                            _collision(geom, _origin((0, 0, 0.04)))],
              _inertial(0.1, (0, 0, 0.04), _cylinder_inertia(0.1, 0.02, 0.08, "z"))),
        _fixed_joint("tool_joint", "ft_sensor_link", "tool_link", tool_origin),
        _link("tcp_link", [], _inertial(1e-4)),
        _fixed_joint("tcp_joint", "tool_link", "tcp_link", _origin(head_xyz, head_rpy)),
    ]


def spoon_head_offset() -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """The spoon head frame in the tool (flange) frame: (xyz, rpy).

    Head frame: origin on the cup's floor at its centre, z = the cup's opening normal (tool -x),
    x = along the handle, outward (tool +z).
    """
    return (0.0, 0.0, SPOON_HANDLE_LENGTH + SPOON_CUP_HALF_LENGTH), (0.0, -math.pi / 2, 0.0)


Vec3 = tuple[float, float, float]


def _spoon_cup_boxes() -> list[tuple[Vec3, Vec3, Vec3]]:
    """Convex pieces of the cup, in the head frame: (size, centre, rpy) boxes."""
    a, b, h, w = SPOON_CUP_HALF_LENGTH, SPOON_CUP_HALF_WIDTH, SPOON_CUP_DEPTH, SPOON_WALL
    boxes = [((2 * a, 2 * b, w), (0, 0, -w / 2), (0, 0, 0))]
    n = 16
    for k in range(n):
        t0, t1 = 2 * math.pi * k / n, 2 * math.pi * (k + 1) / n
        p0 = np.array([a * math.cos(t0), b * math.sin(t0)])
        p1 = np.array([a * math.cos(t1), b * math.sin(t1)])
        mid, seg = (p0 + p1) / 2, p1 - p0
        normal = np.array([seg[1], -seg[0]]) / np.linalg.norm(seg)
        centre = mid + normal * w / 2
        yaw = math.atan2(seg[1], seg[0])
        boxes.append(((float(np.linalg.norm(seg)) + w, w, h), (float(centre[0]), float(centre[1]), h / 2), (0, 0, yaw)))
    return boxes


def _spoon_links(tool_origin: str) -> list[str]:
    handle = (*SPOON_HANDLE_SECTION, SPOON_HANDLE_LENGTH)
    steel = (0.78, 0.80, 0.84, 1.0)
    parts = [
        _visual(_geometry("box", size=handle), _origin((0, 0, SPOON_HANDLE_LENGTH / 2)), steel),
        _collision(_geometry("box", size=handle), _origin((0, 0, SPOON_HANDLE_LENGTH / 2))),
    ]
    head_xyz, head_rpy = spoon_head_offset()
    # The cup's pieces are stored in the tool frame: rotate head-frame boxes by the head offset.
    head_rot = trimesh.transformations.euler_matrix(*head_rpy, axes="sxyz")
    for size, centre, rpy in _spoon_cup_boxes():
        local = trimesh.transformations.euler_matrix(*rpy, axes="sxyz")
        local[:3, 3] = centre
        pose = head_rot @ local
        pose[:3, 3] += head_xyz
        xyz = tuple(pose[:3, 3])
        rpy_tool = trimesh.transformations.euler_from_matrix(pose, axes="sxyz")
        parts.append(_visual(_geometry("box", size=size), _origin(xyz, rpy_tool), steel))
        parts.append(_collision(_geometry("box", size=size), _origin(xyz, rpy_tool)))
    return [
        _link("tool_link", parts, _inertial(SPOON_MASS, (0, 0, 0.1), (2e-4, 2e-4, 1e-5))),
        _fixed_joint("tool_joint", "ft_sensor_link", "tool_link", tool_origin),
        _link("tcp_link", [], _inertial(1e-4)),
        _fixed_joint("tcp_joint", "tool_link", "tcp_link", _origin(head_xyz, head_rpy)),
    ]


# --- bowls, table, grain -------------------------------------------------------------------------
def bowl_mesh(shape: BowlShape) -> trimesh.Trimesh:
    """A closed bowl surface of revolution: outer wall, rim, inner wall, floor."""
    r0, r1, depth, wall, floor = shape.bottom_radius, shape.top_radius, shape.depth, shape.wall, shape.floor
    top = floor + depth
    # Profile (radius, z) around the cross-section, counter-clockwise.
    profile = [(0.0, 0.0), (r0 + wall, 0.0), (r1 + wall, top), (r1, top), (r0, floor), (0.0, floor)]
    return trimesh.creation.revolve(np.array(profile), sections=48)


def bowl_urdf(shape: BowlShape) -> str:
    """Visual: the revolved mesh. Collision: a floor cylinder and 24 tilted wall slabs (all convex)."""
    r0, r1, depth, wall, floor = shape.bottom_radius, shape.top_radius, shape.depth, shape.wall, shape.floor
    parts = [_visual(_geometry("mesh", filename=f"meshes/bowl_{shape.name}.obj"), _origin(), shape.rgba),
             _collision(_geometry("cylinder", radius=r0 + wall, length=floor), _origin((0, 0, floor / 2)))]
    n = 24
    slope = math.atan2(r1 - r0, depth)  # wall tilt from vertical
    slant = math.hypot(r1 - r0, depth)
    r_mid = (r0 + r1) / 2 + wall / 2 * math.cos(slope)
    chord = 2 * (r1 + wall) * math.tan(math.pi / n) + 0.004
    for k in range(n):
        yaw = 2 * math.pi * k / n
        centre = (r_mid * math.cos(yaw), r_mid * math.sin(yaw), floor + depth / 2)
        # A slab whose thin axis is radial, tilted outward by `slope`.
        geom = _geometry("box", size=(wall, chord, slant + wall))
        parts.append(_collision(geom, _origin(centre, _tilted_rpy(yaw, slope))))
    inertial = _inertial(BOWL_MASS, (0, 0, floor), (1e-3, 1e-3, 1e-3))
    return (f'<?xml version="1.0"?>\n<robot name="bowl_{shape.name}">\n'
            + _link("bowl", parts, inertial) + "\n</robot>\n")


def _tilted_rpy(yaw: float, tilt: float) -> tuple[float, float, float]:
    """rpy of a frame rotated by `yaw` about z, then tilted about its own y so its top leans outward."""
    m = trimesh.transformations.euler_matrix(0, 0, yaw, axes="sxyz") @ \
        trimesh.transformations.euler_matrix(0, tilt, 0, axes="sxyz")
    return tuple(trimesh.transformations.euler_from_matrix(m, axes="sxyz"))


def table_mesh() -> trimesh.Trimesh:
    sx, sy, t = TABLE_SIZE
    top = trimesh.creation.box((sx, sy, t))
    top.apply_translation((0, 0, -t / 2))
    legs = []
    for dx in (-1, 1):
        for dy in (-1, 1):
            leg = trimesh.creation.box((0.06, 0.06, TABLE_HEIGHT - t))
            leg.apply_translation((dx * (sx / 2 - 0.06), dy * (sy / 2 - 0.06), -t - (TABLE_HEIGHT - t) / 2))
            legs.append(leg)
    return trimesh.util.concatenate([top, *legs])


def table_urdf() -> str:
    sx, sy, t = TABLE_SIZE
    parts = [_visual(_geometry("mesh", filename="meshes/table.obj"), _origin(), (0.55, 0.42, 0.30, 1.0)),
             _collision(_geometry("box", size=(sx, sy, t)), _origin((0, 0, -t / 2)))]
    return f'<?xml version="1.0"?>\n<robot name="table">\n{_link("table", parts, _inertial(0.0))}\n</robot>\n'


def grain_mesh() -> trimesh.Trimesh:
    """A 20-face icosahedron: grains are 3-4 pixels wide in the crop, so low-poly costs nothing visible."""
    return trimesh.creation.icosphere(subdivisions=0, radius=GRAIN_RADIUS)


def spoon_visual_mesh() -> trimesh.Trimesh:
    """The spoon as one mesh (for figures and docs); the URDF draws the same pieces as boxes."""
    pieces = [trimesh.creation.box((*SPOON_HANDLE_SECTION, SPOON_HANDLE_LENGTH))]
    pieces[0].apply_translation((0, 0, SPOON_HANDLE_LENGTH / 2))
    head_xyz, head_rpy = spoon_head_offset()
    head = trimesh.transformations.euler_matrix(*head_rpy, axes="sxyz")
    head[:3, 3] = head_xyz
    for size, centre, rpy in _spoon_cup_boxes():
        box = trimesh.creation.box(size)
        local = trimesh.transformations.euler_matrix(*rpy, axes="sxyz")
        local[:3, 3] = centre
        box.apply_transform(head @ local)
        pieces.append(box)
    return trimesh.util.concatenate(pieces)


def build(out_dir: Path = URDF_DIR) -> list[Path]:
    """Write every asset; returns the files written."""
    meshes = out_dir / "meshes"
    meshes.mkdir(parents=True, exist_ok=True)
    written = []

    def write(path: Path, text: str) -> None:
        path.write_text(text)
        written.append(path)

    def export(path: Path, mesh: trimesh.Trimesh) -> None:
        mesh.export(path, file_type="obj")
        written.append(path)

    for role in ("master", "slave"):
        write(out_dir / f"ur5_{role}.urdf", arm_urdf(role))
    for shape in BOWLS.values():
        export(meshes / f"bowl_{shape.name}.obj", bowl_mesh(shape))
        write(out_dir / f"bowl_{shape.name}.urdf", bowl_urdf(shape))
    export(meshes / "table.obj", table_mesh())
    write(out_dir / "table.urdf", table_urdf())
    export(meshes / "grain.obj", grain_mesh())
    export(meshes / "spoon.obj", spoon_visual_mesh())
    return written


if __name__ == "__main__":
    for path in build():
        print(path)

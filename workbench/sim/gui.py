"""Running a cell in PyBullet's GUI window in real time."""

from __future__ import annotations

import contextlib
import time

import numpy as np


def gui_is_open(client) -> bool:
    try:
        return client.getConnectionInfo()["isConnected"] == 1
    except Exception:  # noqa: BLE001 - a closed window makes every call fail
        return False


def run_gui_until_closed(cell, on_tick=None) -> None:
    """Step the cell at real time until the window closes; `on_tick(cell)` runs every step."""
    dt = cell.config.physics.time_step
    next_time = time.perf_counter()
    try:
        while gui_is_open(cell.client):
            if on_tick is not None:
                on_tick(cell)
            cell.step()
            next_time += dt
            time.sleep(max(0.0, next_time - time.perf_counter()))
    except KeyboardInterrupt:
        pass


# --- the teleoperation window ---------------------------------------------------------------------------
# Named views of the slave's workspace: (distance m, yaw deg, pitch deg, target xyz). "behind" is the
# operator's: behind the slave, looking along +x, so the keyboard's W is +x and A is +y.
VIEWS = {
    "behind": (0.75, -140.0, -55.0, (0.48, 0.0, 0.03)),
    "above": (0.70, -90.0, -89.0, (0.5, 0.0, 0.0)),
    "beside": (0.75, 180.0, -10.0, (0.5, 0.0, 0.08)),  # from +y, the side away from the master
}
B3G_RETURN = 65309
HIDDEN = (0.0, 0.0, -5.0)  # where visual bodies wait, under the floor
VIEW_KEYS = {ord("1"): "behind", ord("2"): "above", ord("3"): "beside"}
NEXT_VIEW_KEY = ord("v")
INSET_KEY = ord("c")  # the Kinect's top-down crop in PyBullet's preview panel, on / off
INSET_PERIOD_S = 0.5


def camera_frame(distance: float, yaw: float, pitch: float, target) -> dict:
    """PyBullet's debug camera (z up) from `resetDebugVisualizerCamera`'s arguments (m, deg, deg, xyz):
    yaw 0 looks along +y, -90 along +x; negative pitch looks down."""
    yaw, pitch = np.radians(yaw), np.radians(pitch)
    forward = np.array([-np.sin(yaw) * np.cos(pitch), np.cos(yaw) * np.cos(pitch), np.sin(pitch)])
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= max(np.linalg.norm(right), 1e-12)
    up = np.cross(right, forward)
    target = np.asarray(target, dtype=float)
    return {"forward": forward, "right": right, "up": up, "target": target, "distance": float(distance),
            "position": target - forward * distance}


def _merge_events(pending: dict, events: dict) -> None:
    for code, state in events.items():
        pending[code] = pending.get(code, 0) | state


# PyBullet's window settings turned off in a teleoperation window: its keyboard shortcuts (W wireframe,
# S shadows, A bounding boxes, I pause, G panels, ... are keys of the key map), its side panels, shadows
# (costly under a software display) and mouse picking (dragging a link would move the arm's copy only).
# `show_inset` brings the panels back with only the RGB preview, for the Kinect's crop (key C).
WINDOW_OFF = ("COV_ENABLE_KEYBOARD_SHORTCUTS", "COV_ENABLE_GUI", "COV_ENABLE_SHADOWS", "COV_ENABLE_MOUSE_PICKING")


def configure_window(client) -> None:
    """Turn `WINDOW_OFF` off in a GUI client."""
    for name in WINDOW_OFF:
        client.configureDebugVisualizer(getattr(client, name), 0)


# --- the window's own process ----------------------------------------------------------------------------
def _visual_body(c, parts) -> int:
    shapes = {"box": c.GEOM_BOX, "cylinder": c.GEOM_CYLINDER, "sphere": c.GEOM_SPHERE}
    kinds, extents, radii, lengths, positions, orientations, colors = [], [], [], [], [], [], []
    for kind, size, (xyz, quat), rgba in parts:
        kinds.append(shapes[kind])
        extents.append(list(size) if kind == "box" else [0.0, 0.0, 0.0])
        radii.append(float(size[0]) if kind == "cylinder" else float(size) if kind == "sphere" else 0.0)
        lengths.append(float(size[1]) if kind == "cylinder" else 0.0)
        positions.append(list(xyz))
        orientations.append(list(quat))
        colors.append(list(rgba))
    visual = c.createVisualShapeArray(shapeTypes=kinds, halfExtents=extents, radii=radii, lengths=lengths,
                                      visualFramePositions=positions, visualFrameOrientations=orientations,
                                      rgbaColors=colors)
    return c.createMultiBody(baseMass=0, baseVisualShapeIndex=visual, basePosition=HIDDEN)


def show_inset(client, on: bool) -> None:
    """PyBullet's side panels with only the RGB preview (where `getCameraImage` draws), or no panels."""
    client.configureDebugVisualizer(client.COV_ENABLE_GUI, int(on))
    for name, value in (("COV_ENABLE_RGB_BUFFER_PREVIEW", int(on)), ("COV_ENABLE_DEPTH_BUFFER_PREVIEW", 0),
                        ("COV_ENABLE_SEGMENTATION_MARK_PREVIEW", 0)):
        client.configureDebugVisualizer(getattr(client, name), value)


def _display_main(config, conn, view, width: int, height: int, fps: float = 12.0, inset_on: bool = False) -> None:
    """The window's process: builds the display-only world, then applies what the physics sends and sends
    the window's key events back, at most `fps` frames a second. It runs at a lower priority and with
    one software-rendering thread, so the physics keeps its core; the physics never waits for it."""
    import os

    from workbench.sim.cell import ScoopCell

    os.environ.setdefault("LP_NUM_THREADS", "1")  # Mesa's llvmpipe: one rendering thread, not one per core
    with contextlib.suppress(OSError):
        os.nice(int(os.environ.get("WORKBENCH_WINDOW_NICE", "5")))
    try:
        window = ScoopCell(config, gui=True, settle=False,
                           gui_options=f"--width={width} --height={height} --minGraphicsUpdateTimeMs={1000 / fps:.0f}")
        c = window.client
        configure_window(c)
        c.resetDebugVisualizerCamera(*VIEWS[view])
    except Exception as err:  # noqa: BLE001 - reported to the parent, which raises it
        conn.send(("error", f"{type(err).__name__}: {err}"))
        return
    conn.send(("ready", None))
    inset, last_inset = inset_on, -float("inf")
    show_inset(c, inset)
    bodies: dict[int, int] = {}
    items: dict[object, int] = {}
    arms = {"slave": window.slave, "master": window.master}
    last = time.perf_counter()
    while True:
        time.sleep(max(0.0, last + 1.0 / fps - time.perf_counter()))
        last = time.perf_counter()
        frame: dict = {"joints": {}, "grains": {}, "place": {}, "text": {}, "line": {}, "define": [], "view": None,
                       "inset": None}
        if not conn.poll(0.05):
            messages = []
        else:
            messages = []
            while conn.poll():
                messages.append(conn.recv())
        for kind, payload in messages:  # coalesce: only the latest of each thing is drawn
            if kind == "quit":
                window.close()
                return
            if kind == "frame":
                for key in ("joints", "grains", "place", "text", "line"):
                    frame[key].update(payload.get(key, {}))
                frame["define"] += payload.get("define", [])
                frame["view"] = payload.get("view") or frame["view"]
                if payload.get("inset") is not None:
                    frame["inset"] = payload["inset"]
        keys: dict[int, int] = {}

        def collect_keys(keys=keys) -> None:  # between draw calls too: a press and its release keep their timing
            _merge_events(keys, c.getKeyboardEvents())

        try:
            for local, parts in frame["define"]:
                bodies[local] = _visual_body(c, parts)
            if frame["view"]:
                c.resetDebugVisualizerCamera(*VIEWS[frame["view"]])
            if frame["inset"] is not None and frame["inset"] != inset:
                inset = frame["inset"]
                show_inset(c, inset)
            if inset and time.perf_counter() - last_inset > INSET_PERIOD_S:
                last_inset = time.perf_counter()  # the Kinect's crop, drawn into the preview panel
                c.getCameraImage(window.config.camera.crop, window.config.camera.crop, window.camera.view,
                                 window.camera.crop_projection, renderer=c.ER_BULLET_HARDWARE_OPENGL)
            for role, q in frame["joints"].items():
                arm = arms[role]
                c.resetJointStatesMultiDof(arm.body, arm.joint_indices, [[float(v)] for v in q])
            for k, xyz in frame["grains"].items():
                c.resetBasePositionAndOrientation(window.grain_ids[k], list(xyz), (0, 0, 0, 1))
            for local, (xyz, quat) in frame["place"].items():
                c.resetBasePositionAndOrientation(bodies[local], list(xyz), list(quat))
            collect_keys()
            for key, (start, end, color, width) in frame["line"].items():
                items[key] = c.addUserDebugLine(start, end, color, lineWidth=width,
                                                replaceItemUniqueId=items.get(key, -1))
                collect_keys()
            for key, (text, xyz, color, size) in frame["text"].items():
                items[key] = c.addUserDebugText(text, xyz, color, textSize=size, replaceItemUniqueId=items.get(key, -1))
                collect_keys()
        except c.error:  # the window was closed
            conn.send(("closed", None))
            return
        if keys:
            conn.send(("keys", keys))


class TeleopWindow:
    """PyBullet's window for a person at the controls, drawn by a process of its own.

    The physics stays in `cell` (a DIRECT world). The window is a second world, built from the same
    `CellConfig` in another process and never stepped: `sync()` sends it the arms' joints, the grains
    that moved and the overlay's changes, and collects its key events. Under a software-rendered display
    a call into a GUI world from the thread that steps the physics cost 4-15 ms (it waits for the render
    thread), which made the controller's ~20 calls a step 7-30x slower than real time (GUI_MAIN_THREAD
    is worse: every call renders a frame). In its own process, at a lower priority, the window draws
    what it can and the physics never waits for it (measured: 1.00x real time with 160 grains).

    PyBullet's keyboard shortcuts are off in it (W wireframe, S shadows, A boxes, I pause, ... are the
    key map's keys), as are its shadows, mouse picking and side panels. Key C shows the panels with only
    the RGB preview, where the Kinect's top-down crop is drawn twice a second (an inset; the panels cover
    the window's edges, so the overlay moves its text inward). Keys 1/2/3 (and V) switch views;
    `keyboard_events()` returns every key event since the last call. Closing the window reads as ENTER.
    """

    def __init__(self, cell, view: str = "behind", width: int = 800, height: int = 600, inset: bool = False,
                 timeout_s: float = 180.0):
        import multiprocessing

        self.cell = cell
        self.aspect = width / height
        self.view_name = view
        context = multiprocessing.get_context("spawn")
        self._conn, child = context.Pipe()
        self.inset = inset
        self._process = context.Process(target=_display_main, args=(cell.config, child, view, width, height),
                                        kwargs={"inset_on": inset}, daemon=True, name="teleop-window")
        self._process.start()
        child.close()
        if not self._conn.poll(timeout_s):
            self._process.terminate()
            raise RuntimeError(f"the PyBullet window did not open within {timeout_s:.0f} s")
        kind, detail = self._conn.recv()
        if kind == "error":
            self._process.join(5)
            raise RuntimeError(f"the PyBullet window failed to open: {detail}")
        self._grains = np.full((len(cell.grain_ids), 3), np.nan)
        self._pending: dict[int, int] = {}
        self._view_keys_down: set[int] = set()
        self._frame = self._new_frame()
        self._next_body = 0
        self.closed = False
        self.frames_sent = 0
        self.sync()

    @staticmethod
    def _new_frame() -> dict:
        return {"joints": {}, "grains": {}, "place": {}, "text": {}, "line": {}, "define": [], "view": None,
                "inset": None}

    # --- the picture ---------------------------------------------------------------------------------
    def sync(self, grain_tolerance: float = 5e-4, draw=None) -> None:
        """Send one frame: the arms' joints, the grains that moved more than `grain_tolerance` m, and what
        `draw()` (the overlay) changed; then collect the window's key events. Never waits for the window."""
        frame = self._frame
        frame["joints"] = {"slave": self.cell.slave.get_q().tolist(), "master": self.cell.master.get_q().tolist()}
        if len(self._grains):
            now = self.cell.grain_positions()
            moved = ~(np.abs(now - self._grains) <= grain_tolerance).all(axis=1)
            frame["grains"] = {int(k): now[k].tolist() for k in np.flatnonzero(moved)}
            self._grains[moved] = now[moved]
        if draw is not None:
            draw()
        if not self.closed:
            try:
                self._conn.send(("frame", frame))
                self.frames_sent += 1
            except (BrokenPipeError, OSError):
                self._closed()
        self._frame = self._new_frame()
        self.poll()

    def _closed(self) -> None:
        self.closed = True
        _merge_events(self._pending, {B3G_RETURN: 3})

    def poll(self) -> None:
        """Collect the window's key events (acting on the view keys)."""
        while not self.closed and self._conn.poll():
            try:
                kind, events = self._conn.recv()
            except (EOFError, OSError):
                self._closed()
                break
            if kind == "closed":
                self._closed()
                break
            for code, state in events.items():
                if code not in VIEW_KEYS and code not in (NEXT_VIEW_KEY, INSET_KEY):
                    continue
                # Act on the press; a quick tap between two polls may arrive as its release alone.
                pressed = bool(state & 2) or (state & 4 and code not in self._view_keys_down)
                if state & 4:
                    self._view_keys_down.discard(code)
                elif state & 3:
                    self._view_keys_down.add(code)
                if not pressed:
                    continue
                if code in VIEW_KEYS:
                    self.set_view(VIEW_KEYS[code])
                elif code == INSET_KEY:
                    self.inset = not self.inset
                    self._frame["inset"] = self.inset
                else:
                    names = list(VIEWS)
                    self.set_view(names[(names.index(self.view_name) + 1) % len(names)])
            _merge_events(self._pending, events)

    def keyboard_events(self) -> dict:
        """Every key event since the last call, `{code: state}` as PyBullet's `getKeyboardEvents`."""
        events, self._pending = self._pending, {}
        return events

    def set_view(self, name: str) -> None:
        self.view_name = name
        self._frame["view"] = name

    def camera(self) -> dict:
        """The view's camera: forward, right, up (unit vectors, world), position, target, distance."""
        return camera_frame(*VIEWS[self.view_name])

    def view_axes(self) -> tuple[np.ndarray, np.ndarray]:
        """(forward, right) of the view projected on the table: what "away" and "right" mean on the screen.

        In a view from above (forward straight down) "away" is the screen's up direction."""
        cam = self.camera()
        forward = cam["forward"] if abs(cam["forward"][2]) < 0.95 else cam["up"]
        forward = np.array([forward[0], forward[1], 0.0])
        forward /= max(np.linalg.norm(forward), 1e-12)
        return forward, np.cross(forward, [0.0, 0.0, 1.0])

    def screen_point(self, u: float, v: float, depth: float = 0.25) -> list[float]:
        """A world point that shows at screen position (u, v) in [-1, 1] (u right, v up), `depth` m in
        front of the camera: debug text placed there sits in front of the scene and stays readable."""
        cam = self.camera()
        half_h = depth * 1.0  # measured in the window: the screen's top edge is 45 deg above its centre
        half_w = half_h * self.aspect
        point = cam["position"] + cam["forward"] * depth + cam["right"] * u * half_w + cam["up"] * v * half_h
        return point.tolist()

    # --- drawing (sent with the next frame) ----------------------------------------------------------
    def visual_body(self, parts) -> int:
        """A visual-only body (no collision, no mass) made of `parts`: (kind, size, (xyz, quaternion xyzw),
        rgba) with kind "box" (size = half extents), "cylinder" (size = (radius, length), along z) or
        "sphere" (size = radius). It starts hidden; returns its handle for `place`."""
        handle = self._next_body
        self._next_body += 1
        self._frame["define"].append((handle, parts))
        return handle

    def place(self, body: int, position, quaternion=(0.0, 0.0, 0.0, 1.0)) -> None:
        self._frame["place"][body] = (list(position), list(quaternion))

    def hide(self, body: int) -> None:
        self.place(body, HIDDEN)

    def line(self, start, end, color, width: float = 1.0, key=None) -> None:
        key = key if key is not None else ("line", len(self._frame["line"]), tuple(start))
        self._frame["line"][key] = (list(start), list(end), list(color), width)

    def text(self, text: str, position, color, size: float = 1.0, key=None) -> None:
        self._frame["text"][key if key is not None else text] = (text, list(position), list(color), size)

    def close(self) -> None:
        if self._process.is_alive():
            with contextlib.suppress(BrokenPipeError, OSError):
                self._conn.send(("quit", None))
            self._process.join(10)
            if self._process.is_alive():
                self._process.terminate()
                self._process.join(5)
        self._conn.close()

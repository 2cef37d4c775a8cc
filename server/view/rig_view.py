"""3D view of the rig with viser, fed from the sample ring at 30 Hz (server process only).

`RigView` owns a `viser.ViserServer` bound to 127.0.0.1 (on a free port by default; its
HTTP and WebSocket are relayed under the console's own port by `server.view.viser_relay`)
and a scene of the pin-on-disk rig in metres (its sizes, scales and meshes are
`server.view.scene`'s), z up, the disk's top face at z = 0 and its axis on the z axis:

- the disk (a cylinder with a radial index stripe, so its turning shows) rotated to the
  measured `disk_angle_deg` about +z, and its wear track (a ring at
  `rig.disk.track_radius_m`) on its top face;
- the specimen carrier (a box) above the track, moved by the measured
  `carrier_position_mm` with the vertical motion scaled up (`vertical_scale`: ×200 by
  default, 50 µm of travel = 1 cm in the scene; the scale is printed in the scene and the
  GUI);
- under the carrier, the specimen holder and pin, hanging from three leaf springs (thin
  boxes, shown only when `rig.suspension.fitted`) or from a rigid adapter; the link
  shortens by the compliance estimated from the measured force (F / effective stiffness,
  to the same vertical scale) and the pin never goes below the disk surface;
- the normal force arrow (a cylinder and a cone pointing down at the contact, beside the
  specimen): 1 cm per 20 N, green while |normal_force_n - normal_force_ref_n| <= 5 N,
  through yellow to red at 50 N.

Horizontal sizes are to scale (track radius); only vertical motion is magnified. Every
value shown is measured or commanded, as in the trace. `update(sample, rig)` is the pure
scene update (tests call it directly); `start()` runs it at 30 Hz from `get_sample()` in
a daemon thread, and it is never called from the control process.

viser has no access control, and its loopback port is open to every process on the
machine (in the network mode too). So the view admits to viser's WebSocket (the scene,
its updates and the GUI) only a connection that presents its `key`, a random secret the
console's relay sends in the `VIEW_KEY_HEADER` header: any other is closed (1008) before
viser sends it a message. The port's plain HTTP answers only viser's own client files,
the same bytes for every installation of viser, no rig data: the browser reaches the view
through the relay (`/viser/`, behind the VIEWER role), never the port itself.
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import io
import logging
import math
import secrets
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any

import viser
from websockets.exceptions import ConnectionClosedOK
from websockets.frames import Close

from tribo.controller.sim.rig_file import RigConfig
from tribo.server.view.scene import (
    ARROW_HEAD_LENGTH,
    ARROW_HEAD_RADIUS,
    ARROW_OFFSET_Y,
    ARROW_SHAFT_RADIUS,
    CARRIER,
    DEFAULT_VERTICAL_SCALE,
    DISK_THICKNESS,
    FORCE_ERROR_BAD_N,
    FORCE_ERROR_OK_N,
    FORCE_SCALE_M_PER_N,
    GREEN,
    HOLDER,
    LINK_LENGTH,
    MIN_ARROW_FORCE_N,
    PIN_LENGTH,
    PIN_RADIUS,
    SPRING,
    SPRING_RADIUS,
    STACK_M,
    TRACK_WIDTH,
    VERTICAL_SCALES,
    ForceArrow,
    annulus,
    auto_vertical_scale,
    finite,
    force_error_color,
    quantised,
    scale_text,
    unit_cone,
    z_quaternion,
)

log = logging.getLogger("tribo.rig_view")

__all__ = ["VIEW_KEY_HEADER", "RigView"]

VIEW_KEY_HEADER = "X-Tribo-View-Key"
"""The header of the WebSocket handshake that carries `RigView.key` (the relay's)."""
REFUSED_CLOSE_CODE = 1008
"""The close code of a connection to viser without the key (policy violation)."""
REFUSED_REASON = "the 3D view is served through the console's /viser/"

UPDATE_HZ = 30.0
READOUT_EVERY = 6
"""The GUI's text readout is refreshed every 6th update (5 Hz at 30 Hz)."""

async def _drop(client_id: Any, message: Any) -> None:
    """The message handler of a refused connection: nothing it sends is acted on."""


async def _closed(*args: Any, **kwargs: Any) -> Any:
    """`recv` of a refused connection: closed, whatever is still in its buffer."""
    raise ConnectionClosedOK(None, Close(REFUSED_CLOSE_CODE, REFUSED_REASON))


class RigView:
    """The rig's 3D scene on its own viser server, updated from the newest sample.

    The viser server starts when the view is built (so the scene exists and `update` can be
    called right away); `start()` adds the 30 Hz update thread, `stop()` ends both.
    """

    def __init__(self, get_sample: Callable[[], Mapping[str, float] | None],
                 get_rig: Callable[[], RigConfig], *, host: str = "127.0.0.1",
                 port: int = 0, vertical_scale: float | None = None,
                 update_hz: float = UPDATE_HZ) -> None:
        self._get_sample = get_sample
        self._get_rig = get_rig
        self._fixed_scale = vertical_scale
        self.update_hz = update_hz
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._last_sample: dict[str, float] = {}
        self._layout_key: tuple | None = None
        self._scale = vertical_scale or DEFAULT_VERTICAL_SCALE
        self._track_key: float | None = None
        self.updates = 0
        self.update_errors = 0
        self._rate_window: list[float] = []
        self._busy_s = 0.0
        self._sent: dict[tuple[int, str], Any] = {}
        self._stopped = False
        self.key = secrets.token_urlsafe(32)
        """What a connection to viser's WebSocket must present (`VIEW_KEY_HEADER`)."""
        self.refused_connections = 0

        # viser prints a banner with its own address even when not verbose; the operator's
        # address is the console's /viser/, so the banner is swallowed
        with contextlib.redirect_stdout(io.StringIO()):
            self.server = viser.ViserServer(host=host, port=port, label="tribo rig",
                                            verbose=False)
        try:
            self._guard()
        except BaseException:
            self.server.stop()
            raise
        log.info("3D rig view: viser on %s:%d", host, self.server.get_port())
        self._build_scene()
        self.update({}, get_rig())

    # --- the key ------------------------------------------------------------------------
    def _guard(self) -> None:
        """Admit to viser's WebSocket only connections that present `key`.

        viser's own WebSocket server (`ViserServer` keeps it as `_websock_server`: viser
        has no public hook for this) calls its connect callbacks with each new connection
        before it sends the connection anything, and keeps the websockets connection, with
        its handshake's headers, in `_live_connections`. A viser without them cannot be
        guarded: the view refuses to start rather than serve the scene to anyone. A refused
        connection's frames, even those that came with its handshake and are already in its
        buffer, are dropped (its `recv` is closed and its client id filtered out of the
        message handler), and a connection the callback cannot find is refused too.
        Checked against viser 1.1.1 and websockets 16.1 (pyproject.toml pins viser < 1.2).
        """
        ws_server = getattr(self.server, "_websock_server", None)
        live = getattr(ws_server, "_live_connections", None)
        loop = getattr(ws_server, "_background_event_loop", None)
        if not (isinstance(live, dict) and isinstance(loop, asyncio.AbstractEventLoop)
                and all(callable(getattr(ws_server, name, None)) for name in (
                    "on_client_connect", "on_client_disconnect",
                    "_handle_incoming_message"))):
            raise RuntimeError(f"viser {viser.__version__} cannot be guarded (its WebSocket "
                               "server is not the one this view knows)")

        refused: set[int] = set()
        handle = ws_server._handle_incoming_message

        async def handle_admitted(client_id: Any, message: Any) -> None:
            if client_id not in refused:  # a refused client's buffered frames are dropped
                await handle(client_id, message)

        ws_server._handle_incoming_message = handle_admitted

        async def admit(conn: Any) -> None:
            connection = self._connection_of(live, conn.client_id)
            if connection is None:  # fail closed: viser is not the one this view knows
                self.refused_connections += 1
                log.error("3D rig view: a connection to viser not found: refused")
                raise ConnectionRefusedError("the 3D view cannot check this connection")
            if not self._presents_key(connection):
                refused.add(conn.client_id)
                conn._handle_incoming_message = _drop  # its own (camera) handlers too
                connection.recv = _closed  # its consumer, started next, reads nothing
                await self._refuse(connection)

        async def forget(conn: Any) -> None:
            refused.discard(conn.client_id)

        ws_server.on_client_connect(admit)
        ws_server.on_client_disconnect(forget)

        async def refuse_earlier() -> None:  # connected before the callback was in place
            refused.update(live)
            await asyncio.gather(*(self._refuse(c) for c in list(live.values())))

        asyncio.run_coroutine_threadsafe(refuse_earlier(), loop).result(timeout=30)

    @staticmethod
    def _connection_of(live: dict, client_id: Any) -> Any:
        """The websockets connection of viser's client `client_id` (None: not found)."""
        return live.get(client_id)

    def _presents_key(self, connection: Any) -> bool:
        request = getattr(connection, "request", None)
        presented = request.headers.get(VIEW_KEY_HEADER, "") if request is not None else ""
        return hmac.compare_digest(presented.encode("utf-8", "surrogateescape"),
                                   self.key.encode())

    async def _refuse(self, connection: Any) -> None:
        self.refused_connections += 1
        if self.refused_connections <= 3:  # a local process may knock often: not every time
            log.warning("3D rig view: refused a connection to viser's port without the key")
        await connection.close(REFUSED_CLOSE_CODE, REFUSED_REASON)

    # --- life cycle ---------------------------------------------------------------------
    @property
    def port(self) -> int:
        """The port viser actually bound (it silently moves on when the one asked is busy)."""
        return self.server.get_port()

    @property
    def client_count(self) -> int:
        return len(self.server.get_clients())

    def start(self) -> None:
        """Start the 30 Hz update thread (once; after `stop` the view cannot restart)."""
        if self._stopped:
            raise RuntimeError("the rig view was stopped")
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, name="tribo-rig-view", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """End the update thread and the viser server (idempotent; the view is done)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
            self._thread = None
        with self._lock:
            if self._stopped:
                return
            self._stopped = True
        self.server.stop()

    def _loop(self) -> None:
        period = 1.0 / self.update_hz
        next_t = time.monotonic()
        while not self._stop.is_set():
            t0 = time.monotonic()
            try:
                sample = self._get_sample()
                if sample is not None:
                    self.update(sample, self._get_rig())
            except Exception:  # the view must never take the server down
                self.update_errors += 1
                if self.update_errors <= 3:
                    log.exception("rig view update failed")
            t1 = time.monotonic()
            self._busy_s += t1 - t0
            self._rate_window.append(t1)
            if len(self._rate_window) > 64:
                del self._rate_window[:-64]
            next_t += period
            if next_t < t1:  # fell behind (e.g. the machine was suspended): skip ahead
                next_t = t1 + period
            self._stop.wait(next_t - t1)

    def info(self) -> dict[str, Any]:
        """Port, connected viser clients, the update loop's figures and the connections
        to viser refused for want of the key (for the API)."""
        w = self._rate_window
        rate = (len(w) - 1) / (w[-1] - w[0]) if len(w) > 1 and w[-1] > w[0] else 0.0
        return {"port": self.port, "clients": self.client_count,
                "running": self._thread is not None and self._thread.is_alive(),
                "updates": self.updates, "update_rate_hz": round(rate, 2),
                "update_busy_s": round(self._busy_s, 3),
                "vertical_scale": self._scale, "vertical_scale_text": scale_text(self._scale),
                "force_scale_m_per_n": FORCE_SCALE_M_PER_N,
                "refused_connections": self.refused_connections}

    # --- read-only views of the scene (tests) -------------------------------------------
    @property
    def disk_handle(self) -> viser.CylinderHandle:
        return self._disk

    @property
    def track_handle(self) -> viser.MeshHandle:
        return self._track

    @property
    def carrier_handle(self) -> viser.BoxHandle:
        return self._carrier

    @property
    def specimen_handle(self) -> viser.BoxHandle:
        """The specimen holder (the pin is its child)."""
        return self._holder

    @property
    def arrow_handle(self) -> ForceArrow:
        return self._arrow

    @property
    def springs_handles(self) -> tuple[viser.BoxHandle, ...]:
        return self._springs

    @property
    def scale_label_handle(self) -> viser.LabelHandle:
        return self._scale_label

    @property
    def vertical_scale(self) -> float:
        """Scene metres per metre of vertical travel."""
        return self._scale

    def set_vertical_scale(self, scale: float | None) -> None:
        """Fix the vertical scale (scene m per m of travel), or None for the automatic one.
        The GUI's "Vertical scale" dropdown calls this; it applies to every viewer."""
        if scale is not None and not (math.isfinite(scale) and scale > 0):
            raise ValueError(f"vertical scale must be positive, got {scale}")
        with self._lock:
            self._fixed_scale = scale
            self.update(self._last_sample, self._get_rig())

    # --- scene --------------------------------------------------------------------------
    def _build_scene(self) -> None:
        s = self.server
        s.scene.set_up_direction("+z")
        # lit without shadow maps or an image-based environment: on a machine without a
        # GPU the browser renders WebGL in software, and these two were most of its cost
        # per frame (bench_dashboard); a sky/ground light keeps the sides readable
        s.scene.configure_default_lights(cast_shadow=False)
        s.scene.configure_environment_map(hdri=None)
        s.scene.add_light_hemisphere("/light/sky", sky_color=(235, 240, 255),
                                     ground_color=(90, 85, 80), intensity=2.0)
        s.scene.add_grid("/grid", width=0.6, height=0.6, cell_size=0.05,
                         position=(0.0, 0.0, -DISK_THICKNESS - 0.06))
        s.scene.add_cylinder("/rig/spindle", radius=0.02, height=0.06, color=(120, 120, 130),
                             position=(0.0, 0.0, -DISK_THICKNESS - 0.03))
        self._disk = s.scene.add_cylinder("/rig/disk", radius=0.14, height=DISK_THICKNESS,
                                          color=(170, 175, 185), radial_segments=96,
                                          position=(0.0, 0.0, -DISK_THICKNESS / 2))
        self._mark = s.scene.add_box("/rig/disk/index_mark", color=(40, 60, 140),
                                     dimensions=(0.1, 0.006, 0.001))
        verts, faces = annulus(0.096, 0.104)
        self._track = s.scene.add_mesh_simple("/rig/disk/wear_track", verts, faces,
                                              color=(90, 70, 55), side="double",
                                              position=(0.0, 0.0, DISK_THICKNESS / 2 + 3e-4))
        self._carrier = s.scene.add_box("/rig/carrier", color=(70, 110, 170),
                                        dimensions=CARRIER)
        self._holder = s.scene.add_box("/rig/carrier/holder", color=(150, 150, 160),
                                       dimensions=HOLDER)
        s.scene.add_cylinder("/rig/carrier/holder/pin", radius=PIN_RADIUS, height=PIN_LENGTH,
                             color=(200, 150, 60),
                             position=(0.0, 0.0, -HOLDER[2] / 2 - PIN_LENGTH / 2))
        self._adapter = s.scene.add_cylinder("/rig/carrier/adapter", radius=0.006,
                                             height=LINK_LENGTH, color=(110, 110, 120))
        springs = []
        for k in range(3):
            a = 2 * math.pi * k / 3 + math.pi / 2
            springs.append(s.scene.add_box(
                f"/rig/carrier/leaf_spring_{k}", color=(210, 210, 220),
                dimensions=(SPRING[0], SPRING[1], LINK_LENGTH),
                wxyz=z_quaternion(math.degrees(a) + 90.0),
                position=(SPRING_RADIUS * math.cos(a), SPRING_RADIUS * math.sin(a), 0.0)))
        self._springs = tuple(springs)
        self._spring_xy = tuple((float(h.position[0]), float(h.position[1])) for h in springs)
        frame = s.scene.add_frame("/rig/normal_force", show_axes=False)
        shaft = s.scene.add_cylinder("/rig/normal_force/shaft", radius=ARROW_SHAFT_RADIUS,
                                     height=0.05, color=GREEN)
        cone_v, cone_f = unit_cone()
        head = s.scene.add_mesh_simple("/rig/normal_force/head", cone_v, cone_f, color=GREEN,
                                       scale=(ARROW_HEAD_RADIUS, ARROW_HEAD_RADIUS,
                                              ARROW_HEAD_LENGTH))
        self._arrow = ForceArrow(frame, shaft, head)
        self._scale_label = s.scene.add_label("/rig/scale_label", "", anchor="bottom-left")
        s.scene.add_label("/rig/normal_force/label", "normal force (1 cm = 20 N)",
                          anchor="center-left", position=(0.012, 0.0, 0.02))

        # folded, and the control panel minimized (a bar the viewer opens): in the
        # dashboard's small frame (viser's narrow layout, a bottom sheet) an open panel
        # covers most of the scene
        with s.gui.add_folder("Rig view", expand_by_default=False):
            self._gui_readout = s.gui.add_markdown("")
            self._gui_scale = s.gui.add_markdown("")
            options = ["auto", *[f"×{v:g}" for v in VERTICAL_SCALES]]
            initial = "auto" if self._fixed_scale is None else f"×{self._fixed_scale:g}"
            if initial not in options:
                options.append(initial)
            self._gui_scale_choice = s.gui.add_dropdown(
                "Vertical scale", options, initial_value=initial,
                hint="Vertical motion is magnified; horizontal sizes are to scale.")

        s.gui.main_panel.minimize()

        @self._gui_scale_choice.on_update
        def _(_event) -> None:
            value = self._gui_scale_choice.value
            self.set_vertical_scale(None if value == "auto" else float(value.lstrip("×")))

        s.initial_camera.position = (0.32, -0.34, 0.22)
        s.initial_camera.look_at = (0.07, 0.0, 0.05)
        s.initial_camera.up = (0.0, 0.0, 1.0)

    def _layout(self, rig: RigConfig) -> None:
        """Static geometry that depends on the rig (and the vertical scale)."""
        r_t = rig.disk.track_radius_m
        fitted = rig.suspension.fitted
        self._scale = self._fixed_scale or auto_vertical_scale(rig)
        r_disk = max(r_t + 0.04, r_t * 1.3)
        self._disk.radius = r_disk
        self._mark.dimensions = (r_disk * 0.9, 0.006, 0.001)
        self._mark.position = (r_disk * 0.45, 0.0, DISK_THICKNESS / 2 + 5e-4)
        if self._track_key != r_t:
            verts, faces = annulus(max(1e-4, r_t - TRACK_WIDTH / 2), r_t + TRACK_WIDTH / 2)
            self._track.vertices = verts
            self._track.faces = faces
            self._track_key = r_t
        for spring in self._springs:
            spring.visible = fitted
        self._adapter.visible = not fitted
        self._arrow.frame.position = (r_t, ARROW_OFFSET_Y, 0.0)
        text = scale_text(self._scale)
        self._scale_label.text = f"{text} · force 1 cm = 20 N"
        home_z = rig.vertical.initial_gap_mm * 1e-3 * self._scale + STACK_M  # carrier at rest
        self._scale_label.position = (r_t + CARRIER[0] / 2 + 0.01, 0.0,
                                      home_z + CARRIER[2] / 2)
        self._gui_scale.content = (
            f"**Scales**: {text} (horizontal to scale); normal force arrow 1 cm = 20 N, "
            f"green within {FORCE_ERROR_OK_N:g} N of the reference, red beyond "
            f"{FORCE_ERROR_BAD_N:g} N. Leaf springs: "
            f"{'fitted' if fitted else 'not fitted'}.")

    def update(self, sample: Mapping[str, float], rig: RigConfig) -> None:
        """Set the scene from one sample (TRACE_COLUMNS keys; missing or NaN values count
        as 0) and the rig's configuration. Pure scene update: no thread, no clock."""
        with self._lock:
            if self._stopped:
                return
            self._last_sample = dict(sample)
            key = (rig.disk.track_radius_m, rig.suspension.fitted,
                   rig.vertical.initial_gap_mm, rig.vertical.lift_height_mm,
                   rig.effective_stiffness_n_per_m, self._fixed_scale)
            with self.server.atomic():
                if key != self._layout_key:
                    self._layout(rig)
                    self._layout_key = key
                self._apply(sample, rig)
            self.updates += 1

    def _put(self, handle: Any, name: str, value: Any) -> None:
        """Assign a handle attribute only when it changed (viser's own check is costly)."""
        key = (id(handle), name)
        if self._sent.get(key) != value:
            setattr(handle, name, value)
            self._sent[key] = value

    def _apply(self, sample: Mapping[str, float], rig: RigConfig) -> None:
        put = self._put
        angle = finite(sample.get("disk_angle_deg")) % 360.0
        travel_m = finite(sample.get("carrier_position_mm")) * 1e-3
        force = finite(sample.get("normal_force_n"))
        ref = finite(sample.get("normal_force_ref_n"))
        scale = self._scale
        r_t = rig.disk.track_radius_m
        gap_m = rig.vertical.initial_gap_mm * 1e-3

        put(self._disk, "wxyz", z_quaternion(round(angle, 2)))

        # carrier: its home puts the unloaded pin tip at the scaled start gap
        carrier_z = gap_m * scale + STACK_M - travel_m * scale
        put(self._carrier, "position", (r_t, 0.0, quantised(carrier_z)))

        # specimen: hangs a link below the carrier; the link gives by F / stiffness
        # (shown down to 15 % of its length), and the pin never enters the disk: travel
        # the force does not explain (wear, a lower surface) closes the link further, and
        # past that the carrier overlaps the holder
        give = max(force, 0.0) / rig.effective_stiffness_n_per_m * scale
        link = max(0.15 * LINK_LENGTH, LINK_LENGTH - give)
        tip_z = carrier_z - CARRIER[2] / 2 - link - HOLDER[2] - PIN_LENGTH
        if tip_z < 0.0:
            link += tip_z
        holder_rel = quantised(-CARRIER[2] / 2 - link - HOLDER[2] / 2)
        put(self._holder, "position", (0.0, 0.0, holder_rel))
        link = max(quantised(link), 1e-4)
        link_mid = quantised(-CARRIER[2] / 2 - link / 2)
        if rig.suspension.fitted:
            for spring, (x, y) in zip(self._springs, self._spring_xy, strict=True):
                put(spring, "dimensions", (SPRING[0], SPRING[1], link))
                put(spring, "position", (x, y, link_mid))
        else:
            put(self._adapter, "height", link)
            put(self._adapter, "position", (0.0, 0.0, link_mid))

        # normal force arrow, tip on the disk beside the specimen
        arrow = self._arrow
        shown = force >= MIN_ARROW_FORCE_N
        put(arrow.frame, "visible", shown)
        if shown:
            length = min(force, rig.load_cell.normal_range_n) * FORCE_SCALE_M_PER_N
            head = quantised(min(ARROW_HEAD_LENGTH, 0.5 * length))
            shaft = quantised(length - head)
            put(arrow.head, "scale", (ARROW_HEAD_RADIUS, ARROW_HEAD_RADIUS, head))
            put(arrow.shaft, "height", shaft)
            put(arrow.shaft, "position", (0.0, 0.0, quantised(head + shaft / 2)))
            color = force_error_color(force - ref)
            put(arrow.shaft, "color", color)
            put(arrow.head, "color", color)

        if self.updates % READOUT_EVERY == 0:
            speed = finite(sample.get("disk_speed_rpm"))
            put(self._gui_readout, "content", (
                f"normal force **{force:.1f} N** (ref {ref:.1f} N)  \n"
                f"disk **{speed:.1f} rpm**, angle {angle:.1f}°  \n"
                f"carrier travel **{travel_m * 1e3:.4f} mm**"))

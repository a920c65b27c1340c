"""The live B-mode image of the simulated probe: a periodic Drake LeafSystem around BModeSimulator."""

from __future__ import annotations

import base64
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from sonographer.errors import SonographerError
from sonographer.geometry import ImageGeometry
from sonographer.imaging.bmode import BModeConfig, BModeSimulator
from sonographer.imaging.phantoms import Phantom
from sonographer.imaging.presets import Preset
from sonographer.planning.callback_timing import TimedCallbacks


@dataclass(frozen=True, eq=False)
class LiveFrame:
    """One tick's sample: probe pose ``X_WI`` (4, 4, metres) and contact force (N), the image-to-world
    pose ``X_WImage`` (4, 4) and the image (uint8 (rows, cols); None until made, on demand)."""

    X_WI: np.ndarray
    force_N: float
    X_WImage: np.ndarray
    image: np.ndarray | None

    def __deepcopy__(self, memo: dict) -> "LiveFrame":
        return self  # never changed once made: copies share it


class UsImageSynthesizer(LeafSystem):
    """Synthesizes the probe's B-mode image from its pose and contact force, every ``period_s``.

    .. pydrake_system::

        name: UsImageSynthesizer
        input_ports:
        - X_WI
        - contact_force
        output_ports:
        - bmode_image
        - X_WImage

    - ``X_WI``: abstract RigidTransform, pose of the probe imaging frame I in W (metres).
    - ``contact_force``: vector (1,), contact force along z_I, N (positive when pressing).
    - ``bmode_image``: abstract np.uint8 (rows, cols), the latest image (row 0 at the probe face).
    - ``X_WImage``: abstract np.ndarray (4, 4), pixel (col, row, 0, 1) -> W, metres, of that image.

    The image is held in abstract state and refreshed by a periodic unrestricted update (50 Hz by
    default, and at initialization), so downstream systems see a zero-order-hold image stream.  With
    :meth:`set_on_demand` the update only samples the pose and force of its tick and the image of that
    sample is made when ``bmode_image`` is first evaluated after it (Drake caches it until the next
    tick): the same images, but none for ticks nobody reads (waiting for the coarse plan, moving
    between search poses); ``n_images`` then counts the images made.  A
    pose off the phantom (approach, retract) gives the no-contact image (noise only) instead of an
    error.  Optionally the image is drawn in Meshcat as a textured quad on the probe's image plane
    (every ``display_period_s``) and every image is appended to an mp4 video (OpenCV ``mp4v``);
    call :meth:`close` to finish the video.

    Args:
        phantom: the phantom (its frame Ph).
        X_WPh: pose of the phantom frame in W.
        preset: preset name or Preset.
        geometry: image geometry (default: the preset's, 256 x 256).
        period_s: image period, s.
        seed: speckle seed.
        gain_db: overrides the preset's gain.
        meshcat: a pydrake Meshcat to draw the image plane in, or None.
        meshcat_path: Meshcat path of the image quad.
        display_period_s: how often the Meshcat texture is refreshed, s.
        video_path: an .mp4 file to write every image to, or None.
        bmode_config: numerical settings of the B-mode model (e.g. its contact tolerance); default
            :class:`~sonographer.imaging.bmode.BModeConfig`'s.
    """

    def __init__(self, phantom: Phantom | str, X_WPh: RigidTransform, preset: Preset | str = "vascular",
                 geometry: ImageGeometry | None = None, period_s: float = 0.02, seed: int = 0,
                 gain_db: float | None = None, meshcat=None, meshcat_path: str = "/imaging/bmode",
                 display_period_s: float = 0.1, video_path: str | Path | None = None,
                 bmode_config: BModeConfig | None = None) -> None:
        super().__init__()
        if not period_s > 0:
            raise SonographerError(f"image period_s must be positive, got {period_s}")
        self._sim = BModeSimulator(phantom, preset, geometry=geometry, seed=seed, gain_db=gain_db,
                                   config=bmode_config if bmode_config is not None else BModeConfig())
        self._X_PhW = RigidTransform(X_WPh).inverse().GetAsMatrix4()
        g = self._sim.geometry
        self._X_IImage = g.X_IImage()
        self.n_images = 0
        self.n_off_phantom = 0
        blank = self._sim.compress_intensity(self._sim._noise2)
        self._blank = blank
        self.DeclareAbstractInputPort("X_WI", AbstractValue.Make(RigidTransform()))
        self.DeclareVectorInputPort("contact_force", 1)
        self._on_demand = False
        self._callbacks = TimedCallbacks("imaging")
        self._frame_state = self.DeclareAbstractState(AbstractValue.Make(
            LiveFrame(X_WI=np.eye(4), force_N=0.0, X_WImage=np.eye(4), image=blank.copy())))
        self.DeclareInitializationUnrestrictedUpdateEvent(self._callbacks.wrap(self._update))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, 0.0, self._callbacks.wrap(self._update))
        ticket = {self.abstract_state_ticket(self._frame_state)}
        self.DeclareAbstractOutputPort(
            "bmode_image", lambda: AbstractValue.Make(blank.copy()), self._callbacks.wrap(self._calc_image),
            prerequisites_of_calc=ticket)
        self.DeclareAbstractOutputPort(
            "X_WImage", lambda: AbstractValue.Make(np.eye(4)), self._calc_pose, prerequisites_of_calc=ticket)
        self._meshcat = meshcat
        self._meshcat_path = meshcat_path
        self._display_period = float(display_period_s)
        self._last_display = -np.inf
        self._video = None
        if video_path is not None:
            self._open_video(Path(video_path), period_s)

    @property
    def simulator(self) -> BModeSimulator:
        """The pure B-mode model (phantom, preset, geometry)."""
        return self._sim

    def set_on_demand(self, on_demand: bool = True) -> None:
        """Make each tick's image only when ``bmode_image`` is evaluated (see the class docstring).

        A video file or a Meshcat view needs every image, so with either the images stay eager."""
        self._on_demand = bool(on_demand)

    def set_callback_timer(self, timer) -> None:
        """Charge this system's callbacks to ``timer`` (a ``CallbackTimer``) as "imaging"; None: untimed."""
        self._callbacks.timer = timer

    # ---------------------------------------------------------------------------------- events
    def _update(self, context, state) -> None:
        X_WI = self.get_input_port(0).Eval(context)
        X_WI = X_WI.GetAsMatrix4() if isinstance(X_WI, RigidTransform) else np.asarray(X_WI, dtype=float)
        force = float(self.get_input_port(1).Eval(context)[0])
        eager = not self._on_demand or self._video is not None or self._meshcat is not None
        image = self._make_image(X_WI, force) if eager else None
        frame = LiveFrame(X_WI=X_WI, force_N=force, X_WImage=X_WI @ self._X_IImage, image=image)
        state.get_mutable_abstract_state(int(self._frame_state)).set_value(frame)
        if image is None:
            return
        if self._video is not None:
            import cv2

            self._video.write(cv2.cvtColor(image, cv2.COLOR_GRAY2BGR))
        t = context.get_time()
        if t < self._last_display:  # a new simulation (time restarted) with this system
            self._last_display = -np.inf
        if self._meshcat is not None and t - self._last_display >= self._display_period - 1e-9:
            self._last_display = t
            draw_image_plane(self._meshcat, self._meshcat_path, image, self._sim.geometry, X_WI)

    def _make_image(self, X_WI: np.ndarray, contact_force_N: float) -> np.ndarray:
        self.n_images += 1
        return self.image_for(X_WI, contact_force_N)

    def image_for(self, X_WI: np.ndarray, contact_force_N: float) -> np.ndarray:
        """The image (uint8 (rows, cols)) for a world pose ``X_WI`` (4, 4); blank off the phantom."""
        X_PhI = self._X_PhW @ X_WI
        try:
            return self._sim.image(X_PhI, contact_force_N)
        except SonographerError:
            self.n_off_phantom += 1
            return self._blank.copy()

    def _calc_image(self, context, output) -> None:
        frame: LiveFrame = context.get_abstract_state(int(self._frame_state)).get_value()
        output.set_value(frame.image if frame.image is not None else self._make_image(frame.X_WI, frame.force_N))

    def _calc_pose(self, context, output) -> None:
        output.set_value(context.get_abstract_state(int(self._frame_state)).get_value().X_WImage)

    # ----------------------------------------------------------------------------------- video
    def _open_video(self, path: Path, period_s: float) -> None:
        import cv2

        from sonographer.reporting import check_output_path

        path = check_output_path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        g = self._sim.geometry
        fps = 1.0 / period_s
        writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (g.cols, g.rows), True)
        if not writer.isOpened():
            raise SonographerError(f"cannot open video {path} for writing (OpenCV mp4v)")
        self._video = writer
        self.video_path = path

    def close(self) -> None:
        """Finishes the video file, if any (safe to call twice)."""
        if self._video is not None:
            self._video.release()
            self._video = None

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass


# --------------------------------------------------------------------------------- meshcat quad
def image_plane_gltf(image: np.ndarray, geometry: ImageGeometry) -> str:
    """An embedded glTF 2.0 document (str) of the image as a textured quad in the imaging frame I.

    The quad spans x_I in [-width/2, width/2], y_I = 0, z_I in [0, depth], metres; texture row 0 is
    at the probe face.  It is double-sided and unlit.
    """
    import cv2

    ok, png = cv2.imencode(".png", np.ascontiguousarray(image))
    if not ok:
        raise SonographerError("cannot encode the B-mode image as PNG")
    w, d = geometry.width_m, geometry.depth_m
    positions = np.array([[-w / 2, 0, 0], [w / 2, 0, 0], [w / 2, 0, d], [-w / 2, 0, d]], dtype=np.float32)
    uvs = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=np.float32)
    indices = np.array([0, 1, 2, 0, 2, 3], dtype=np.uint16)
    blob = positions.tobytes() + uvs.tobytes() + indices.tobytes()
    doc = {
        "asset": {"version": "2.0", "generator": "sonographer"},
        "extensionsUsed": ["KHR_materials_unlit"],
        "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2,
                                    "material": 0}]}],
        "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}, "metallicFactor": 0.0,
                                                "roughnessFactor": 1.0},
                       "doubleSided": True, "extensions": {"KHR_materials_unlit": {}}}],
        "textures": [{"source": 0, "sampler": 0}],
        "samplers": [{"magFilter": 9729, "minFilter": 9729}],
        "images": [{"uri": "data:image/png;base64," + base64.b64encode(png.tobytes()).decode()}],
        "buffers": [{"byteLength": len(blob),
                     "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 48},
                        {"buffer": 0, "byteOffset": 48, "byteLength": 32},
                        {"buffer": 0, "byteOffset": 80, "byteLength": 12}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
             "min": positions.min(axis=0).tolist(), "max": positions.max(axis=0).tolist()},
            {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"},
            {"bufferView": 2, "componentType": 5123, "count": 6, "type": "SCALAR"}],
    }
    return json.dumps(doc)


def draw_image_plane(meshcat, path: str, image: np.ndarray, geometry: ImageGeometry, X_WI: np.ndarray) -> None:
    """Draws ``image`` in Meshcat at ``path`` as a textured quad on the image plane of pose ``X_WI``."""
    from pydrake.common import MemoryFile
    from pydrake.geometry import InMemoryMesh, Mesh

    gltf = image_plane_gltf(image, geometry)
    mesh = Mesh(InMemoryMesh(mesh_file=MemoryFile(gltf, ".gltf", "bmode_image.gltf")))
    meshcat.SetObject(path, mesh)
    meshcat.SetTransform(path, RigidTransform(np.asarray(X_WI, dtype=float)))

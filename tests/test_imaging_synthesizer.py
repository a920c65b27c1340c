"""UsImageSynthesizer: periodic images equal to the pure model, image-to-world pose, video, Meshcat quad."""

import base64
import json

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource

from sonographer.geometry import ImageGeometry
from sonographer.imaging.phantoms import get_phantom
from sonographer.systems.us_image_synthesizer import UsImageSynthesizer, image_plane_gltf

X_WPh = RigidTransform(RollPitchYaw(0.0, 0.0, 0.4), [0.55, -0.05, 0.08])
GEOMETRY = ImageGeometry(depth_m=0.05, rows=96, cols=80)


def build(X_WI, force=5.0, **kwargs):
    b = DiagramBuilder()
    syn = b.AddSystem(UsImageSynthesizer(get_phantom("vessel_seen"), X_WPh, "vascular", GEOMETRY, **kwargs))
    pose = b.AddSystem(ConstantValueSource(AbstractValue.Make(RigidTransform(X_WI))))
    f = b.AddSystem(ConstantVectorSource([force]))
    b.Connect(pose.get_output_port(), syn.GetInputPort("X_WI"))
    b.Connect(f.get_output_port(), syn.GetInputPort("contact_force"))
    return b.Build(), syn


def target_X_WI():
    return X_WPh.GetAsMatrix4() @ get_phantom("vessel_seen").target_pose_Ph()


def test_ports_period_and_images_equal_the_pure_model():
    X_WI = target_X_WI()
    diagram, syn = build(X_WI)
    assert [syn.get_input_port(i).get_name() for i in range(2)] == ["X_WI", "contact_force"]
    assert [syn.get_output_port(i).get_name() for i in range(2)] == ["bmode_image", "X_WImage"]
    sim = Simulator(diagram)
    sim.Initialize()
    sim.AdvanceTo(0.1)
    # Initialization plus periodic updates at 0, 0.02, ..., 0.08 s (Drake handles the events at the
    # final time 0.1 s at the start of the next step).
    assert syn.n_images == 1 + 5
    ctx = syn.GetMyContextFromRoot(sim.get_context())
    image = syn.GetOutputPort("bmode_image").Eval(ctx)
    X_WImage = syn.GetOutputPort("X_WImage").Eval(ctx)
    X_PhI = X_WPh.inverse().GetAsMatrix4() @ X_WI
    assert image.dtype == np.uint8 and image.shape == (96, 80)
    assert np.array_equal(image, syn.simulator.image(X_PhI, 5.0))
    assert np.allclose(X_WImage, X_WI @ GEOMETRY.X_IImage())
    # Pixel (col, row) of the lumen centre maps to the vessel centerline in W.
    p, _ = get_phantom("vessel_seen").centerline_Ph()
    row = 0.036 / GEOMETRY.dz - 0.5
    p_W = X_WImage @ np.array([GEOMETRY.cols / 2 - 0.5, row, 0.0, 1.0])
    assert np.allclose(p_W[:3], X_WPh.multiply(p), atol=1e-9)


def test_off_phantom_pose_gives_the_blank_image_not_an_error():
    X_WI = target_X_WI()
    X_WI[:3, 3] += [0.5, 0.0, 0.1]
    diagram, syn = build(X_WI)
    sim = Simulator(diagram)
    sim.Initialize()
    ctx = syn.GetMyContextFromRoot(sim.get_context())
    assert syn.GetOutputPort("bmode_image").Eval(ctx).max() <= 1 and syn.n_off_phantom == 1


def test_the_default_gel_coupling_images_a_lifted_probe_a_dry_one_does_not():
    """1 mm above the surface the default 3 mm (gel) tolerance gives an image, a dry 0.3 mm one the blank."""
    from sonographer.imaging.bmode import BModeConfig

    X_WI = target_X_WI()
    X_WI[:3, 3] -= 0.001 * X_WI[:3, 2]  # 1 mm back along the beam axis z_I: above the surface
    images = []
    for config in (BModeConfig(contact_tolerance_m=0.3e-3), None):
        diagram, syn = build(X_WI, bmode_config=config)
        sim = Simulator(diagram)
        sim.Initialize()
        images.append(syn.GetOutputPort("bmode_image").Eval(syn.GetMyContextFromRoot(sim.get_context())))
    assert images[0].max() <= 1 and images[1].mean() > 20


def test_video_has_one_frame_per_image(tmp_path):
    import cv2

    path = tmp_path / "bmode.mp4"
    diagram, syn = build(target_X_WI(), video_path=path)
    sim = Simulator(diagram)
    sim.Initialize()
    sim.AdvanceTo(0.06)
    syn.close()
    cap = cv2.VideoCapture(str(path))
    frames = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    cap.release()
    assert frames == syn.n_images == 1 + 3


def test_gltf_quad_carries_the_image_and_meshcat_draws_it():
    image = np.random.default_rng(0).integers(0, 256, (96, 80), dtype=np.uint8)
    doc = json.loads(image_plane_gltf(image, GEOMETRY))
    import cv2

    png = base64.b64decode(doc["images"][0]["uri"].split(",", 1)[1])
    decoded = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_GRAYSCALE)
    assert np.array_equal(decoded, image)
    assert doc["accessors"][0]["max"] == pytest.approx([GEOMETRY.width_m / 2, 0.0, GEOMETRY.depth_m])
    from pydrake.geometry import Meshcat

    meshcat = Meshcat()
    diagram, syn = build(target_X_WI(), meshcat=meshcat, meshcat_path="/test/bmode")
    sim = Simulator(diagram)
    sim.Initialize()
    assert meshcat.HasPath("/test/bmode")

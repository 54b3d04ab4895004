from __future__ import annotations

import numpy as np
import pytest

from service.core.hand_model import HandModel, available_hands, load_hand
from service.core.kernels import link_poses_batch
from service.core.structure import hand_arrays, link_names
from service.core.urdf import hand_from_urdf, urdf_from_hand
from tests.core import reference


def test_shipped_model_matches_the_public_urdf(model: HandModel, shared_urdf: str) -> None:
    imported = hand_from_urdf(shared_urdf, source=model.source)
    assert imported == model


def test_model_has_the_papers_structure(model: HandModel) -> None:
    assert available_hands() == ["allegro_right"]
    assert model.root_link == "palm_link"
    assert model.reference_joint == "joint_12.0"
    assert model.tip_radius == pytest.approx(0.012)
    assert model.actuated_joint_names == [f"joint_{k}.0" for k in range(16)]
    assert [f.role for f in model.fingers] == ["thumb", "index", "middle", "ring"]
    assert model.finger("middle").joints == ("joint_4.0", "joint_5.0", "joint_6.0", "joint_7.0")
    assert len(model.boxes) == 17  # palm + 4 links x 4 fingers


def test_json_round_trip(model: HandModel) -> None:
    assert HandModel.from_json(model.to_json()) == model


def test_urdf_export_reloads_to_the_same_kinematics(model: HandModel) -> None:
    reloaded = hand_from_urdf(urdf_from_hand(model), source=model.source)
    rng = np.random.default_rng(1)
    lim = np.array(
        [[model.joint(n).lower, model.joint(n).upper] for n in model.actuated_joint_names]
    )
    q = lim[:, 0] + rng.random((20, 16)) * (lim[:, 1] - lim[:, 0])
    a = link_poses_batch(q, hand_arrays(model))
    b = link_poses_batch(q, hand_arrays(reloaded))
    np.testing.assert_allclose(a, b, atol=1e-12)
    assert reloaded.boxes == model.boxes
    assert reloaded.tip_radius == model.tip_radius


def test_compiled_fk_matches_the_loop_reference(model: HandModel) -> None:
    arrays = hand_arrays(model)
    rng = np.random.default_rng(2)
    q = rng.uniform(-1.0, 1.5, (5, 16))
    poses = link_poses_batch(q, arrays)
    names = link_names(model)
    for s in range(5):
        ref = reference.link_poses(model, q[s])
        for k, name in enumerate(names):
            np.testing.assert_allclose(poses[s, k], ref[name], atol=1e-12)


def test_unknown_hand_and_bad_structure(model: HandModel) -> None:
    with pytest.raises(KeyError, match="unknown hand"):
        load_hand("nope")
    data = model.as_dict()
    data["fingers"] = data["fingers"][::-1]
    with pytest.raises(ValueError, match="fingers must be"):
        HandModel.from_dict(data)
    bent = model.as_dict()
    for j in bent["joints"]:
        if j["name"] == "joint_5.0":
            j["axis"] = [1.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="must flex about local y"):
        hand_arrays(HandModel.from_dict(bent))

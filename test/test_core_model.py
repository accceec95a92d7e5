"""
The sagittal URDF loaded by balance_ros.core.model.robot against the figures.

Of shared/models.md.
"""
import hashlib
from pathlib import Path

from balance_ros.core.errors import ModelError
from balance_ros.core.model.robot import load_model, RobotModel
import numpy as np
import pinocchio as pin
import pytest

# shared/models.md, sagittal model (link 1 = both legs, link 2 = pelvis + torso).
LEGS_MASS = 19.474
TRUNK_MASS = 29.492
TOTAL_MASS = 48.966
LEGS_COM = 0.4297        # above the ankle
HIP_HEIGHT = 0.661       # ankle to hip
TRUNK_COM = 0.2611       # above the hip
HEAD_HEIGHT = 1.4918     # 0.661 + 0.8308
GRAVITY = 9.81


def _link_com_heights(model: RobotModel) -> dict[str, float]:
    """Upright world height of every body's CoM, by body name."""
    pm = model.pin_model
    data = pm.createData()
    pin.forwardKinematics(pm, data, np.zeros(model.nq))
    heights = {}
    for frame in pm.frames:
        if frame.type == pin.FrameType.BODY and pm.inertias[frame.parentJoint].mass > 0:
            com = data.oMi[frame.parentJoint].act(pm.inertias[frame.parentJoint].lever)
            heights[frame.name] = float(com[2])
    return heights


def test_masses(sagittal_model: RobotModel) -> None:
    """Link and total masses are Table I lumped as in models.md."""
    pm = sagittal_model.pin_model
    masses = {pm.names[j]: pm.inertias[j].mass for j in range(1, pm.njoints)}
    assert masses['ankle'] == pytest.approx(LEGS_MASS, abs=1e-6)
    assert masses['hip'] == pytest.approx(TRUNK_MASS, abs=1e-6)
    assert sagittal_model.total_mass == pytest.approx(TOTAL_MASS, abs=0.01)
    assert sagittal_model.weight == pytest.approx(TOTAL_MASS * GRAVITY, abs=0.1)


def test_com_and_head_heights(sagittal_model: RobotModel) -> None:
    """Upright CoM heights of both links and the head height."""
    heights = _link_com_heights(sagittal_model)
    assert heights['legs'] == pytest.approx(LEGS_COM, abs=1e-9)
    assert heights['trunk'] == pytest.approx(HIP_HEIGHT + TRUNK_COM, abs=1e-9)
    assert sagittal_model.head_height() == pytest.approx(HEAD_HEIGHT, abs=1e-9)
    assert sagittal_model.upright_frame_height('trunk') == pytest.approx(HIP_HEIGHT, abs=1e-9)


def test_positive_ankle_angle_leans_backward(sagittal_model: RobotModel) -> None:
    """Sign convention: positive angles are counter-clockwise in x-z, i.e. lean towards -x."""
    pm = sagittal_model.pin_model
    data = pm.createData()
    head = pm.getFrameId('head')
    for q, expected_x in (([0.1, 0.0], -HEAD_HEIGHT * np.sin(0.1)),
                          ([0.0, 0.2], -(HEAD_HEIGHT - HIP_HEIGHT) * np.sin(0.2))):
        pin.framesForwardKinematics(pm, data, np.array(q))
        assert data.oMf[head].translation[0] == pytest.approx(expected_x, abs=1e-12)


def test_joint_names_and_limits(sagittal_model: RobotModel) -> None:
    """Joint order (ankle, hip), state order, and limits as written in the URDF."""
    assert sagittal_model.joint_names == ('ankle', 'hip')
    assert sagittal_model.nq == 2 and sagittal_model.nx == 4
    assert sagittal_model.state_names == ('ankle.position', 'hip.position', 'ankle.velocity',
                                          'hip.velocity')
    np.testing.assert_allclose(sagittal_model.position_lower, [-0.52, -2.18], atol=1e-12)
    np.testing.assert_allclose(sagittal_model.position_upper, [0.79, 0.52], atol=1e-12)
    np.testing.assert_allclose(sagittal_model.effort_limit, [50.0, 157.0], atol=1e-12)


def test_foot_joint_mask(sagittal_model: RobotModel) -> None:
    """Only the ankle is attached to the foot."""
    np.testing.assert_array_equal(sagittal_model.foot_joint_mask, [1.0, 0.0])


def test_foot_limits(sagittal_model: RobotModel) -> None:
    """The CoP half-length is the ankle torque cap / body weight; friction passes through."""
    foot = sagittal_model.foot_limits(0.7)
    assert foot.cop_half_length == pytest.approx(50.0 / (TOTAL_MASS * GRAVITY), rel=1e-4)
    assert foot.cop_half_width == pytest.approx(50.0 / (TOTAL_MASS * GRAVITY), rel=1e-4)
    assert foot.friction_coefficient == 0.7


@pytest.mark.parametrize(('height', 'link', 'joint_id', 'local_z'), [
    (0.0, 'legs', 1, 0.0),
    (0.3, 'legs', 1, 0.3),
    (0.66, 'legs', 1, 0.66),
    (0.662, 'trunk', 2, 0.662 - HIP_HEIGHT),
    (1.1, 'trunk', 2, 1.1 - HIP_HEIGHT),
    (HEAD_HEIGHT, 'trunk', 2, HEAD_HEIGHT - HIP_HEIGHT),
])
def test_push_point(sagittal_model: RobotModel, height: float, link: str, joint_id: int,
                    local_z: float) -> None:
    """Legs below the hip (0.661 m), trunk above; the local point sits at that height upright."""
    point = sagittal_model.push_point(height)
    assert point.link_name == link
    assert point.joint_id == joint_id
    assert point.height == height
    np.testing.assert_allclose(point.local_point, [0.0, 0.0, local_z], atol=1e-12)


@pytest.mark.parametrize('height', [-0.01, HEAD_HEIGHT + 0.01, 3.0])
def test_push_point_outside_body(sagittal_model: RobotModel, height: float) -> None:
    """Heights below the ground or above the head raise ModelError."""
    with pytest.raises(ModelError, match='outside the body'):
        sagittal_model.push_point(height)


def test_unknown_push_frame(sagittal_urdf: Path) -> None:
    """A push frame the URDF does not have is a ModelError naming the file."""
    with pytest.raises(ModelError, match='no frame named') as info:
        load_model(sagittal_urdf, push_frame='hat')
    assert str(sagittal_urdf) in str(info.value)


def test_missing_file(tmp_path: Path) -> None:
    """A URDF path that does not exist."""
    path = tmp_path / 'nope.urdf'
    with pytest.raises(ModelError, match='not found') as info:
        load_model(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize('text', ['<robot name="x"><link', 'this is not XML', ''])
def test_malformed_xml(tmp_path: Path, text: str) -> None:
    """Unparseable files are ModelErrors naming the file."""
    path = tmp_path / 'broken.urdf'
    path.write_text(text)
    with pytest.raises(ModelError) as info:
        load_model(path)
    assert str(path) in str(info.value)


HIP_LIMIT = '<limit lower="-2.18" upper="0.52" effort="157" velocity="20"/>'


@pytest.mark.parametrize(('old', 'new'), [
    (HIP_LIMIT, ''),                                           # revolute joint without <limit>
    (HIP_LIMIT, '<limit effort="157" velocity="20"/>'),        # no position limits
    (HIP_LIMIT, '<limit lower="0.5" upper="0.5" effort="157" velocity="20"/>'),  # empty range
    ('effort="157"', 'effort="0"'),                            # no effort limit
    ('<joint name="hip" type="revolute">', '<joint name="hip" type="continuous">'),  # unbounded
], ids=['no-limit-tag', 'no-position-limits', 'empty-range', 'zero-effort', 'continuous'])
def test_joint_without_limits(tmp_path: Path, sagittal_urdf: Path, old: str, new: str) -> None:
    """A joint without usable limits is a ModelError naming the file."""
    source = sagittal_urdf.read_text()
    assert old in source
    path = tmp_path / 'unlimited.urdf'
    path.write_text(source.replace(old, new))
    with pytest.raises(ModelError) as info:
        load_model(path)
    assert str(path) in str(info.value)


def test_checksum_is_file_sha256(sagittal_model: RobotModel, sagittal_urdf: Path) -> None:
    """The model checksum is the SHA-256 of the URDF bytes."""
    assert sagittal_model.checksum == hashlib.sha256(sagittal_urdf.read_bytes()).hexdigest()

"""Hand-eye and fixed-camera calibration on simulated data: noisy poses and corners, and rendered images.

The acceptance bar of the issue: the recovered ``T_tcp_cam`` within 3 mm and
0.5 degrees of the truth.
"""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from zsip.perception.calibration import (
    CalibrationError,
    calibrate_fixed_camera,
    calibrate_hand_eye,
    check_projection,
    load_calibration,
    pose_error,
    save_calibration,
    view_from_image,
    view_from_pose,
)
from zsip.sim.poses import look_at_pose

K = np.array([[433.0, 0.0, 319.5], [0.0, 433.0, 239.5], [0.0, 0.0, 1.0]])
SIZE = 0.09


def _truth():
    X = np.eye(4)  # a wrist camera 5 cm behind the fingers' axis, 7 cm above the TCP, looking along them
    X[:3, :3] = Rotation.from_euler("z", 180, degrees=True).as_matrix()
    X[:3, 3] = [-0.05, 0.0, -0.0737]
    M = np.eye(4)
    M[:3, 3] = [0.255, -0.235, 0.0005]
    return X, M


def _noisy_views(X, M, n, rng, pixel_noise=0.3, pos_noise=0.0002, rot_noise_deg=0.02):
    views = []
    for k in range(n):
        tilt, az, d = np.radians(rng.uniform(12, 35)), 2 * np.pi * k / n + rng.uniform(0, 0.4), rng.uniform(0.3, 0.5)
        pos = M[:3, 3] + d * np.array([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)])
        roll = rng.uniform(-0.6, 0.6)
        C = look_at_pose(pos, M[:3, 3] + np.r_[rng.normal(0, 0.02, 2), 0], (np.cos(roll), np.sin(roll), 0)).matrix()
        T_base_tcp = C @ np.linalg.inv(X)
        noisy = T_base_tcp.copy()  # the robot's reported pose: repeatability-sized noise
        noisy[:3, 3] += rng.normal(0, pos_noise, 3)
        noisy[:3, :3] = Rotation.from_rotvec(rng.normal(0, np.radians(rot_noise_deg), 3)).as_matrix() @ noisy[:3, :3]
        views.append(view_from_pose(noisy, np.linalg.inv(C) @ M, K, SIZE, pixel_noise=pixel_noise, rng=rng))
    return views


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_hand_eye_recovers_the_mount_from_noisy_poses_within_3mm_and_half_a_degree(seed):
    X, M = _truth()
    views = _noisy_views(X, M, 15, np.random.default_rng(seed))
    r = calibrate_hand_eye(views, SIZE)
    mm, deg = pose_error(r.T_tcp_cam, X)
    assert mm < 3.0 and deg < 0.5, (mm, deg)
    assert pose_error(r.T_base_marker, M)[0] < 3.0
    assert r.reprojection_px < 1.0 and r.n_views == 15 and r.method == "park+reprojection"


def test_the_reprojection_refinement_is_what_gets_there():
    """Single-marker PnP poses alone (OpenCV's closed forms) are cm off; the corner refinement is not."""
    X, M = _truth()
    views = _noisy_views(X, M, 15, np.random.default_rng(0))
    raw = pose_error(calibrate_hand_eye(views, SIZE, refine=False).T_tcp_cam, X)
    refined = pose_error(calibrate_hand_eye(views, SIZE).T_tcp_cam, X)
    assert refined[0] < raw[0] and refined[0] < 3.0


def test_hand_eye_from_rendered_images_of_the_simulated_marker():
    """The wrist camera of the simulated Panda sees the marker from poses reached by IK; the images are detected."""
    from zsip.robot.kinematics import PandaIK, pose_matrix
    from zsip.sim.poses import CV_TO_MJ
    from zsip.sim.world import HOME_JOINTS, World

    world = World([])
    ik = PandaIK()
    try:
        tcp, cam = world.model.site("panda/tcp").id, "cam1"
        truth = None
        views = []
        rng = np.random.default_rng(3)
        for k in range(8):
            tilt, az = np.radians(rng.uniform(15, 30)), 2 * np.pi * k / 8
            marker = np.array([0.255, -0.235, 0.0])
            pos = marker + 0.38 * np.array([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)])
            if pos[0] < 0.15:
                continue
            C = look_at_pose(pos, marker).matrix()
            res = ik.solve(pose_matrix(C[:3, 3], C[:3, :3] @ CV_TO_MJ), HOME_JOINTS, site="cam1_site",
                           restarts=(HOME_JOINTS,))
            if not res.ok:
                continue
            world.set_arm(res.q)
            T_base_tcp = pose_matrix(world.data.site_xpos[tcp], world.data.site_xmat[tcp].reshape(3, 3))
            truth = np.linalg.inv(T_base_tcp) @ world.camera_info(cam).T_base_cam
            v = view_from_image(world.render_rgb(cam), world.camera_info(cam).K, SIZE, 0, T_base_tcp=T_base_tcp)
            if v is not None:
                views.append(v)
        assert len(views) >= 5
        r = calibrate_hand_eye(views, SIZE)
        mm, deg = pose_error(r.T_tcp_cam, truth)
        assert mm < 3.0 and deg < 0.5, (mm, deg)
        # the check: the marker's corners through the result land on the detected ones
        world.set_arm(HOME_JOINTS)
        T_base_tcp = pose_matrix(world.data.site_xpos[tcp], world.data.site_xmat[tcp].reshape(3, 3))
        chk = check_projection(world.render_rgb(cam), world.camera_info(cam).K, T_base_tcp @ r.T_tcp_cam,
                               r.T_base_marker, SIZE)
        assert chk.max_px < 1.5
        # cam2 from the marker located through the hand-eye result
        f2 = world.render("cam2", depth=False)
        v2 = view_from_image(f2.rgb, f2.camera.K, SIZE)
        c2 = calibrate_fixed_camera([v2], r.T_base_marker, SIZE)
        mm2, deg2 = pose_error(c2.T_base_cam, f2.camera.T_base_cam)
        assert mm2 < 40 and deg2 < 2.0  # one 9 cm marker 0.9 m away at an 18 degree grazing angle
        assert c2.reprojection_px < 1.0
    finally:
        world.close()


def test_degenerate_views_are_refused_with_what_is_needed():
    X, M = _truth()
    views = _noisy_views(X, M, 6, np.random.default_rng(0))
    with pytest.raises(CalibrationError, match="at least 3 views"):
        calibrate_hand_eye(views[:2], SIZE)
    same = [views[0]] * 4
    with pytest.raises(CalibrationError, match="tilted differently"):
        calibrate_hand_eye(same, SIZE)
    with pytest.raises(CalibrationError, match="unknown hand-eye method"):
        calibrate_hand_eye(views, SIZE, method="magic")


def test_calibration_files_round_trip_and_are_checked(tmp_path):
    X, M = _truth()
    r = calibrate_hand_eye(_noisy_views(X, M, 10, np.random.default_rng(0)), SIZE)
    path = save_calibration(tmp_path / "calib" / "hand_eye.yaml", r)
    data = load_calibration(path, "hand_eye")
    assert np.allclose(data["T_tcp_cam"], r.T_tcp_cam) and data["marker"]["size_m"] == SIZE
    assert set(data["residual"]) == {"reprojection_px_rms", "marker_position_mm_rms", "marker_rotation_deg_rms"}
    with pytest.raises(CalibrationError, match="expected fixed_camera"):
        load_calibration(path, "fixed_camera")
    with pytest.raises(CalibrationError, match="does not exist"):
        load_calibration(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("kind: hand_eye\nT_tcp_cam: [[1, 0], [0, 1]]\n")
    with pytest.raises(Exception, match="4x4"):
        load_calibration(bad)



def test_rotation_vector_matches_scipy():
    from scipy.spatial.transform import Rotation

    from codesign.control.policy import _rotation_vector

    rng = np.random.default_rng(3)
    axes = rng.standard_normal((50, 3))
    vecs = axes / np.linalg.norm(axes, axis=1, keepdims=True) * rng.uniform(0.0, 3.0, (50, 1))  # angles below pi
    vecs[0] = 0.0
    vecs[1] = [1e-10, 0.0, 0.0]
    mats = Rotation.from_rotvec(vecs).as_matrix()
    np.testing.assert_allclose(_rotation_vector(mats), vecs, atol=1e-7)


def _rolling_frames(omega_y: float, dt: float, frames: int, ext_rate: float = 0.0):
    """An icosahedron rolling about the world y axis at ``omega_y`` rad/s (no noise), as the actor
    sees it; its true velocity is that of rolling without slip on the lowest foot."""
    from scipy.spatial.transform import Rotation

    m = parse("icosahedron")
    d = m.directions
    out = []
    for k in range(frames):
        rot = Rotation.from_rotvec([0.0, omega_y * dt * k, 0.0]).as_matrix()
        axis = d @ rot.T
        ext = np.full(len(d), -0.02 + ext_rate * dt * k)
        out.append(Observation(
            time_s=dt * k, rotation=rot[None], gravity_body=(-rot[2])[None], lin_vel=np.zeros((1, 3)),
            ang_vel=np.array([[0.0, omega_y, 0.0]]), leg_axis=axis[None], leg_pos=ext[None],
            leg_vel=np.full((1, len(d)), ext_rate), contact=np.zeros((1, len(d))), command=np.array([[0.8, 0.0]]),
            prev_action=np.zeros((1, len(d))), leg_dirs=d))
    return out


def test_leg_odometry_recovers_rolling_without_slip_on_the_lowest_foot():
    """v = -w x (p_foot - r_f e3) for the stance foot: here w = 2 rad/s about y, so v_x is about
    2 x (0.52 - 0.02 + 0.06) times the foot's depth (its axis' downward component)."""
    from codesign.control.policy import _FOOT_HOME_M, _FOOT_RADIUS_M, FeatureMap

    fm = FeatureMap(velocity="odometry")
    frames = _rolling_frames(2.0, 0.04, 2)
    fm(frames[0])
    est = fm._odometry_velocity(frames[1])
    # Reference: mid-interval geometry, the lowest foot alone (the others are centimetres higher).
    mid = 0.5 * (frames[0].leg_axis[0] + frames[1].leg_axis[0])
    low = int(np.argmin(mid[:, 2]))
    lever = mid[low] * (_FOOT_HOME_M - 0.02) - np.array([0.0, 0.0, _FOOT_RADIUS_M])
    expected = -np.cross([0.0, 2.0, 0.0], lever)
    np.testing.assert_allclose(est[0], expected, atol=0.02)
    assert est[0, 0] > 0.9  # rolling forward about +y moves the core along +x


def test_leg_odometry_reads_the_rotation_change_not_the_gyro_and_the_default_does_not():
    from codesign.control.policy import HISTORY_FRAMES, FeatureMap

    # After the first frame (gyro) has left the three-frame history.
    frames = _rolling_frames(2.0, 0.04, 1 + HISTORY_FRAMES)
    noisy = [Observation(**{**f.__dict__, "ang_vel": f.ang_vel + np.array([[0.7, -0.4, 0.2]])}) for f in frames]
    odo_clean, odo_noisy = FeatureMap(velocity="odometry"), FeatureMap(velocity="odometry")
    roll_clean, roll_noisy = FeatureMap(velocity="rolling"), FeatureMap(velocity="rolling")
    for clean, noise in zip(frames, noisy):
        a, b = odo_clean(clean), odo_noisy(noise)
        c, d = roll_clean(clean), roll_noisy(noise)
    # The velocity modulators (forward speed error, lateral velocity) on the constant harmonic.
    cols = [2 * N_HARMONICS, 3 * N_HARMONICS]
    np.testing.assert_allclose(b[..., cols], a[..., cols], atol=1e-12)
    assert not np.allclose(d[..., cols], c[..., cols], atol=0.1)


def test_unknown_velocity_estimate_is_refused():
    from codesign.control.policy import FeatureMap

    with pytest.raises(UserError, match="unknown velocity estimate 'gps'; expected one of rolling, odometry"):
        FeatureMap(velocity="gps")

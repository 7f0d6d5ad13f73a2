"""Ruckig smoothing: limits at every output sample, passing through the reproduced samples."""

from __future__ import annotations

import numpy as np
import pytest

from oc_imitation import smooth


def _samples(robot, N: int, cycles: int) -> np.ndarray:
    """HOAP-2 joint samples at 15 Hz, rest to rest, joint j doing (j % 3 + 1) * cycles cycles."""
    u = np.linspace(0.0, 1.0, N)[:, None]
    middle = 0.5 * (robot.lower + robot.upper) - 0.2  # well inside the joint limits
    return middle + 0.2 * (1.0 - np.cos(2 * np.pi * u * (np.arange(8) % 3 + 1) * cycles))


def _assert_within_limits(out, v_max, a_max, j_max, dispatch_hz=500.0) -> None:
    assert np.all(np.abs(out.velocity) <= v_max * (1 + 1e-9))
    assert np.all(np.abs(out.acceleration) <= a_max * (1 + 1e-9))
    jerk = np.diff(out.acceleration, axis=0) * dispatch_hz  # mean jerk between samples
    assert np.all(np.abs(jerk) <= j_max * (1 + 1e-6))
    assert np.all(np.isfinite(out.position))


@pytest.mark.parametrize("cycles", [1, 4])
def test_output_respects_velocity_acceleration_and_jerk_limits(hoap2, cycles: int) -> None:
    trajectory = _samples(hoap2, 60, cycles)
    v_max, a_max, j_max = 2.0, 20.0, 300.0
    out = smooth(trajectory, hoap2, v_max=v_max, a_max=a_max, j_max=j_max)
    _assert_within_limits(out, v_max, a_max, j_max)
    assert np.allclose(np.diff(out.t), 1 / 500)
    # the fast case asks more than the limits allow: it must have bent the samples' timing
    raw_speed = np.abs(np.diff(trajectory, axis=0)).max() * 15
    assert (raw_speed > v_max) == (out.max_deviation > 1e-3)


def test_default_limits_come_from_the_robot_and_are_respected(hoap2) -> None:
    """v_max is the URDF's; a_max and j_max the documented defaults of a revolute joint, not
    a multiple of the control rate."""
    from oc_imitation.kinematics.limits_file import REVOLUTE_ACCELERATION, REVOLUTE_JERK

    out = smooth(_samples(hoap2, 40, 1), hoap2)
    v_max = hoap2.velocity_limit
    np.testing.assert_array_equal(out.a_max, REVOLUTE_ACCELERATION)
    np.testing.assert_array_equal(out.j_max, REVOLUTE_JERK)
    assert np.all(out.a_max < v_max * 15)
    _assert_within_limits(out, v_max, REVOLUTE_ACCELERATION, REVOLUTE_JERK)


def _fast(v_max: np.ndarray) -> dict[str, np.ndarray]:
    """Limits that let a joint reach full speed within one 15 Hz sample period: the tests of
    the approach and of the catch-up follow a controller's jump at its velocity limits."""
    return {"v_max": v_max, "a_max": v_max * 15, "j_max": v_max * 225}


def test_passes_through_every_sample_and_starts_and_ends_at_rest(hoap2) -> None:
    trajectory = _samples(hoap2, 30, 2)
    out = smooth(trajectory, hoap2)
    for k, time in enumerate(out.sample_times):
        i = int(round(time * 500))
        if abs(i / 500 - time) < 1e-9:  # output samples that fall on a sample time
            np.testing.assert_allclose(out.position[i], trajectory[k], atol=1e-9)
    np.testing.assert_allclose(out.position[0], trajectory[0], atol=1e-12)
    np.testing.assert_allclose(out.position[-1], trajectory[-1], atol=1e-6)
    np.testing.assert_allclose(out.velocity[[0, -1]], 0.0, atol=1e-6)


def test_a_slow_trajectory_keeps_the_sample_clock(hoap2) -> None:
    trajectory = _samples(hoap2, 60, 1)
    out = smooth(trajectory, hoap2)
    assert out.max_deviation < 1e-8
    np.testing.assert_allclose(out.sample_times, np.arange(60) / 15.0, atol=1e-9)
    # between samples it stays close to the linear interpolation of the samples
    linear = np.column_stack([np.interp(out.t, np.arange(60) / 15.0, trajectory[:, j])
                              for j in range(8)])
    assert np.abs(out.position - linear).max() < 5e-3


def test_samples_on_a_joint_limit_are_not_overshot(hoap2) -> None:
    j = hoap2.joint_index("r_eb")
    trajectory = np.tile(hoap2.neutral(), (30, 1))
    u = np.linspace(0.0, 1.0, 30)
    # the elbow swings up to its upper limit and back, as a reproduction held by the limit does
    trajectory[:, j] = np.minimum(hoap2.upper[j] - 0.6 + 1.2 * np.sin(np.pi * u), hoap2.upper[j])
    out = smooth(trajectory, hoap2)
    assert np.any(np.isclose(trajectory[:, j], hoap2.upper[j]))
    assert out.position[:, j].max() <= hoap2.upper[j] + 1e-9


def test_degenerate_trajectories_give_finite_constant_output(hoap2) -> None:
    still = np.tile(np.linspace(-0.5, 0.5, 8), (20, 1))
    out = smooth(still, hoap2)
    assert np.abs(out.position - still[0]).max() < 1e-12
    assert np.all(out.velocity == 0) and out.max_deviation == 0
    single = smooth(still[:1], hoap2)
    assert single.position.shape == (1, 8) and single.max_deviation == 0


def test_limits_must_be_positive_and_finite(hoap2) -> None:
    with pytest.raises(ValueError, match="v_max"):
        smooth(_samples(hoap2, 5, 1), v_max=0.0)
    with pytest.raises(ValueError, match="robot"):
        smooth(_samples(hoap2, 5, 1))


def _jump_then_stir(robot, N: int = 60) -> np.ndarray:
    """As the controller started off its path: two steps at the velocity limit, then a slow
    stir on the samples' clock."""
    start = 0.5 * (robot.lower + robot.upper)
    step = robot.velocity_limit / 15.0
    u = np.linspace(0.0, 1.0, N - 2)[:, None]
    stir = start + 2 * step + 0.1 * np.sin(2 * np.pi * 2 * u) * (np.arange(8) % 2)
    return np.vstack([start, start + step, stir])


def test_an_approach_lets_the_stream_keep_the_clock_after_a_jump(hoap2) -> None:
    """Followed sample by sample from rest, the jump makes the stream lag for good (the
    deviation is the stir's speed times the lag); with an approach of up to 3 samples it
    reaches the path by its own move and then passes every sample on the samples' clock."""
    trajectory = _jump_then_stir(hoap2)
    lagging = smooth(trajectory, hoap2, **_fast(hoap2.velocity_limit))
    out = smooth(trajectory, hoap2, approach=3, **_fast(hoap2.velocity_limit))
    assert lagging.max_deviation > 0.01 and lagging.approach == 1
    assert out.max_deviation < 1e-3 and 1 < out.approach <= 3
    k0 = out.approach
    assert np.all(np.isnan(out.sample_times[1:k0]))
    np.testing.assert_allclose(out.sample_times[k0:] - out.sample_times[k0],
                               np.arange(60 - k0) / 15.0, atol=1e-9)
    # the approach is not faster than the samples it replaces
    assert out.sample_times[k0] >= k0 / 15.0 - 1e-12
    v_max = hoap2.velocity_limit
    _assert_within_limits(out, v_max, v_max * 15, v_max * 15 * 15)
    np.testing.assert_allclose(out.velocity[[0, -1]], 0.0, atol=1e-9)


def test_a_lag_is_caught_up_instead_of_carried_to_the_end(hoap2) -> None:
    """Without an approach the stream falls behind the samples' clock (from sample 1) at the
    second jump, then catches up as fast as the limits allow: the lag at the last sample is
    far below the largest one."""
    out = smooth(_jump_then_stir(hoap2), hoap2, **_fast(hoap2.velocity_limit))
    lag = out.sample_times[1:] - out.sample_times[1] - np.arange(59) / 15.0
    assert lag.max() > 0.05 and abs(lag[-1]) < 0.1 * lag.max()


#: Talos's left arm reaching for an unreachable pan (the controller at its velocity limits,
#: turning every step): the spline's state at sample 3 is one Ruckig finds no profile to.
TALOS_STEPS = np.array([
    [1.439896632895, 0.0, -1.178097245095, 0.0, 0.0, 0.0],
    [1.195896632895, -0.30533333333333335, -1.4834305784283335, 8.463296881125341e-07,
     -0.11733333333333333, -0.11733333333333333],
    [0.951896632895, -0.6106666666666667, -1.5641220173446875, -0.1299991536703119,
     -0.23466666666666666, 0.0],
    [0.707896632895, -0.8666016502519794, -1.2587886840113542, -0.2599991536703119,
     -0.11733333333333333, 0.11733333333333333],
    [0.46389663289500005, -0.6012881259405021, -0.9534553506780209, -0.3899991536703119, 0.0,
     0.12225775217298021],
    [0.21989663289500005, -0.2959547926071687, -0.8202458606858509, -0.5199991536703119,
     0.11733333333333333, 0.23959108550631353]])
TALOS_V_MAX = np.array([3.66, 4.58, 4.58, 1.95, 1.76, 1.76])


def test_a_sample_state_ruckig_cannot_reach_is_passed_at_rest() -> None:
    out = smooth(TALOS_STEPS, approach=3, **_fast(TALOS_V_MAX))
    _assert_within_limits(out, TALOS_V_MAX, TALOS_V_MAX * 15, TALOS_V_MAX * 225)
    for k in range(out.approach, len(TALOS_STEPS)):  # every followed sample is passed
        i = int(np.argmin(np.abs(out.t - out.sample_times[k])))
        assert np.abs(out.position[i] - TALOS_STEPS[k]).max() < TALOS_V_MAX.max() / 500
    np.testing.assert_allclose(out.position[-1], TALOS_STEPS[-1], atol=1e-9)


def test_joints_held_still_amid_rounding_noise_are_smoothed() -> None:
    """A reproduction holds some joints still for many samples, up to rounding (1e-16 rad);
    the spline through them leaves ~1e-15 velocities that made Ruckig's time synchronisation
    fail (seen in a HOAP-2 fondue scene). The stream must pass, and hold those joints."""
    rng = np.random.default_rng(0)
    N, n = 60, 8
    t = np.linspace(0.0, 1.0, N)
    traj = np.tile(rng.uniform(-1.0, 1.0, n), (N, 1))
    traj[:, :3] += 0.3 * np.sin(2 * np.pi * t)[:, None] * (t > 0.5)[:, None]
    traj[:, 3:] += rng.normal(scale=1e-16, size=(N, n - 3))
    out = smooth(traj, rate_hz=15.0, v_max=2.0)
    assert np.all(np.isfinite(out.position))
    assert np.abs(out.position[:, 3:] - traj[0, 3:]).max() < 1e-9

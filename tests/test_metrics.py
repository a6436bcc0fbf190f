"""dualarm_drake.analysis.metrics on synthetic logs whose scores are known in closed form."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dualarm_drake.analysis import metrics
from dualarm_drake.robot.iiwa import EFFORT_LIMITS_ARRAY, POSITION_LIMITS

DT = 1e-3


def make_log(duration: float = 10.0, dt: float = DT) -> dict[str, np.ndarray]:
    """A quiet log: everything zero, the desired internal force +-15 N in y, F_eI on target."""
    t = np.arange(round(duration / dt)) * dt
    n = t.size
    zeros = {k: np.zeros((n, 14)) for k in ("q", "v", "tau", "q_d", "v_d")}
    F_eId = np.zeros((n, 12))
    F_eId[:, 1], F_eId[:, 7] = 15.0, -15.0
    return {
        "t": t,
        **zeros,
        "p_obj": np.zeros((n, 3)),
        "p_obj_d": np.zeros((n, 3)),
        "F_A": np.zeros((n, 6)),
        "F_B": np.zeros((n, 6)),
        "F_eI": F_eId.copy(),
        "F_eId": F_eId,
    }


# ------------------------------------------------------------------------------ tracking


def test_constant_position_offset_gives_its_norm():
    log = make_log(2.0)
    log["p_obj_d"][:] = [0.2, 0.0, 0.8]
    log["p_obj"][:] = [0.2 - 0.003, 0.004, 0.8]  # error norm 5 mm
    out = metrics.object_tracking_metrics(log, after=0.5)
    for key in ("pos_err_rms_m", "pos_err_max_m", "pos_err_rms_after_m", "pos_err_max_after_m"):
        assert out[key] == pytest.approx(0.005, rel=1e-9)
    assert out["rot_err_rms_rad"] is None and out["rot_err_max_after_rad"] is None


def test_position_error_after_window_ignores_the_start():
    log = make_log(2.0)
    t = log["t"]
    log["p_obj"][:, 0] = np.where(t < 0.5, 0.1, 0.002)  # 100 mm before 0.5 s, 2 mm after
    out = metrics.object_tracking_metrics(log, after=0.5)
    assert out["pos_err_max_m"] == pytest.approx(0.1)
    assert out["pos_err_rms_after_m"] == pytest.approx(0.002)
    assert out["pos_err_rms_m"] == pytest.approx(math.sqrt(0.25 * 0.1**2 + 0.75 * 0.002**2))


def test_orientation_error_when_present():
    log = make_log(1.0)
    log["rot_err"] = np.tile([0.0, 0.03, 0.04], (log["t"].size, 1))
    out = metrics.object_tracking_metrics(log, after=0.5)
    assert out["rot_err_rms_rad"] == pytest.approx(0.05)
    assert out["rot_err_max_after_rad"] == pytest.approx(0.05)


# ------------------------------------------------------------------------------ settling


@pytest.mark.parametrize("tau_c", [0.2, 0.5, 1.3])
def test_first_order_approach_settles_at_tau_ln20(tau_c):
    log = make_log(10.0)
    t = log["t"]
    log["F_eI"][:, 1] = 15.0 * (1.0 - np.exp(-t / tau_c))
    out = metrics.internal_force_metrics(log)
    t_s = tau_c * math.log(20.0)
    assert t_s <= out["fI_settling_time_s"] <= t_s + DT
    # |e| = 15 exp(-t/tau) after t_s: its max is the band edge, its RMS an integral.
    assert out["fI_err_max_after_settling_N"] == pytest.approx(0.75, rel=1e-2)
    T, ts = t[-1], out["fI_settling_time_s"]
    ms = 225.0 * tau_c / (2 * (T - ts)) * (math.exp(-2 * ts / tau_c) - math.exp(-2 * T / tau_c))
    assert out["fI_err_rms_after_settling_N"] == pytest.approx(math.sqrt(ms), rel=1e-2)
    assert out["fI_target_N"] == 15.0
    assert out["fI_final_N"] == pytest.approx(15.0, abs=1e-2)


def test_settling_counts_the_last_exit_from_the_band():
    log = make_log(5.0)
    t = log["t"]
    y = np.where(t < 1.0, 0.0, 15.0)
    y[(t >= 2.0) & (t < 2.1)] = 16.0  # +6.7 %: out of the band until 2.1 s
    log["F_eI"][:, 1] = y
    out = metrics.internal_force_metrics(log)
    assert out["fI_settling_time_s"] == pytest.approx(2.1, abs=DT)
    assert out["fI_err_max_after_settling_N"] == 0.0


def test_signal_on_target_from_the_start_settles_at_t0():
    out = metrics.internal_force_metrics(make_log(1.0))
    assert out["fI_settling_time_s"] == 0.0 and out["fI_err_rms_after_settling_N"] == 0.0


def test_never_settling_is_none_and_json_safe():
    log = make_log(2.0)
    log["F_eI"][:, 1] = 0.0
    out = metrics.internal_force_metrics(log)
    assert out["fI_settling_time_s"] is None
    assert out["fI_err_rms_after_settling_N"] is None
    assert metrics.settling_time(log["t"], log["F_eI"][:, 1], 15.0) == math.inf
    json.dumps(out, allow_nan=False)


def test_settling_of_arm_b_component():
    log = make_log(4.0)
    log["F_eI"][:, 7] = -15.0 * (1.0 - np.exp(-log["t"] / 0.4))
    out = metrics.internal_force_metrics(log, component=7)
    assert out["fI_settling_time_s"] == pytest.approx(0.4 * math.log(20.0), abs=DT)
    assert out["fI_target_N"] == -15.0


def test_settling_against_zero_target_is_an_error():
    with pytest.raises(ValueError, match="zero"):
        metrics.settling_index(np.ones(10), 0.0)


# ------------------------------------------------------------------------------ chattering


def _sine_log(freqs_amps, duration=10.0):
    log = make_log(duration)
    t = log["t"]
    log["tau"][:, 1] = sum(a * np.sin(2 * np.pi * f * t) for f, a in freqs_amps)
    return log


def test_50hz_sine_is_all_high_frequency_1hz_sine_none():
    t = make_log()["t"]
    hi = metrics.high_frequency_power_fraction(t, 3.0 * np.sin(2 * np.pi * 50 * t))
    lo = metrics.high_frequency_power_fraction(t, 3.0 * np.sin(2 * np.pi * 1 * t))
    assert hi > 0.999
    assert lo < 1e-3
    # The chattering amplitude: all of the 50 Hz tone, almost none of the 1 Hz one.
    p2p_hi = metrics.high_frequency_peak_to_peak(t, 3.0 * np.sin(2 * np.pi * 50 * t))
    p2p_lo = metrics.high_frequency_peak_to_peak(t, 3.0 * np.sin(2 * np.pi * 1 * t))
    assert p2p_hi == pytest.approx(6.0, rel=0.02)
    assert p2p_lo < 0.03


def test_power_fraction_of_a_two_tone_mix():
    t = make_log()["t"]
    a1, a50 = 4.0, 1.0
    tau = a1 * np.sin(2 * np.pi * t) + a50 * np.sin(2 * np.pi * 50 * t)
    frac = metrics.high_frequency_power_fraction(t, tau, transient=0.0)
    assert frac == pytest.approx(a50**2 / (a1**2 + a50**2), abs=2e-3)
    # The part above 10 Hz is the 50 Hz tone: peak to peak 2 * a50 (sampled at its peaks).
    assert metrics.high_frequency_peak_to_peak(t, tau, transient=0.0) == pytest.approx(
        2 * a50, rel=1e-2
    )


def test_constant_and_linear_torques_have_no_chattering():
    t = make_log(2.0)["t"]
    for tau in (np.full(t.size, 7.0), 3.0 + 2.0 * t):
        assert metrics.high_frequency_power_fraction(t, tau) == pytest.approx(0.0, abs=1e-12)
        assert metrics.high_frequency_peak_to_peak(t, tau) == pytest.approx(0.0, abs=1e-9)


def test_square_wave_tick_to_tick_change():
    log = make_log(2.0)
    t = log["t"]
    amp, half = 2.5, 10  # +-2.5 N m, switching every 10 samples (50 Hz)
    k = np.arange(t.size)
    tau = amp * (-1.0) ** (k // half)
    n_steps = t.size - 1
    switches = n_steps // half
    rms = metrics.chatter_rms(t, tau, transient=0.0)
    assert rms == pytest.approx(2 * amp * math.sqrt(switches / n_steps), rel=1e-12)
    assert metrics.chatter_max(t, tau, transient=0.0) == pytest.approx(2 * amp)
    assert metrics.peak_to_peak(t, tau, transient=0.0) == pytest.approx(2 * amp)
    # In the per-joint dict of a log, on joint A2 only.
    log["tau"][:, 1] = tau
    out = metrics.torque_metrics(log, transient=0.0)
    assert out["dtau_max_Nm_A2"] == pytest.approx(2 * amp)
    assert out["dtau_rms_Nm_A2"] == pytest.approx(rms)
    assert out["dtau_max_Nm_A1"] == 0.0
    assert out["dtau_max_Nm_max"] == pytest.approx(2 * amp)
    assert out["tau_hf_frac_A2"] > 0.9


def test_transient_window_is_excluded_from_chattering():
    log = make_log(2.0)
    t = log["t"]
    log["tau"][:, 0] = np.where(t < 0.2, 100.0 * (-1.0) ** np.arange(t.size), 1.0)
    out = metrics.torque_metrics(log, transient=0.2)
    assert out["dtau_max_Nm_A1"] == 0.0 and out["tau_p2p_Nm_A1"] == 0.0
    assert out["tau_peak_Nm_A1"] == 100.0  # the peak is over the whole run


# ------------------------------------------------------------------------------ saturation


def test_time_at_effort_limit():
    log = make_log(3.0)
    t = log["t"]
    lim = np.tile(EFFORT_LIMITS_ARRAY, 2)
    log["tau"][(t >= 1.0) & (t < 1.5), 0] = lim[0]  # A1 at +limit for 0.5 s
    log["tau"][t < 0.3, 13] = -lim[13]  # B7 at -limit for 0.3 s, 0.1 s of it after 0.2 s
    log["tau"][t >= 2.0, 4] = 0.998 * lim[4]  # A5 just below 0.999 limit: not counted
    out = metrics.torque_metrics(log)
    assert out["sat_time_s_A1"] == pytest.approx(0.5, abs=DT)
    assert out["sat_time_s_B7"] == pytest.approx(0.3, abs=DT)
    assert out["sat_time_s_A5"] == 0.0
    assert out["sat_time_total_s"] == pytest.approx(0.8, abs=2 * DT)
    assert out["sat_time_total_after_transient_s"] == pytest.approx(0.6, abs=2 * DT)
    assert out["tau_peak_Nm_A1"] == lim[0] and out["tau_peak_Nm_max"] == lim[0]


def test_joint_limit_margin():
    log = make_log(1.0)
    log["q"][:, 1] = np.linspace(0.0, -2.0, log["t"].size)  # A2 reaches -2 rad
    log["q"][:, 9] = 1.0  # B3
    out = metrics.circle_metrics(log)
    assert out["q_limit_margin_min_rad"] == pytest.approx(POSITION_LIMITS[1] - 2.0)
    assert out["q_limit_margin_rad_A2"] == pytest.approx(POSITION_LIMITS[1] - 2.0)
    assert out["q_limit_margin_rad_B3"] == pytest.approx(POSITION_LIMITS[2] - 1.0)
    assert out["q_limit_margin_rad_A1"] == pytest.approx(POSITION_LIMITS[0])


# ------------------------------------------------------------------------------ experiments

CIRCLE_KEYS = {
    "after_s",
    "transient_s",
    "duration_s",
    "pos_err_rms_m",
    "pos_err_max_m",
    "pos_err_rms_after_m",
    "pos_err_max_after_m",
    "rot_err_rms_rad",
    "rot_err_max_rad",
    "rot_err_rms_after_rad",
    "rot_err_max_after_rad",
    "fI_settling_time_s",
    "fI_err_rms_after_settling_N",
    "fI_err_max_after_settling_N",
    "fI_final_N",
    "fI_target_N",
    "sat_time_total_s",
    "sat_time_total_after_transient_s",
    "q_limit_margin_min_rad",
}
PER_JOINT = (
    "dtau_rms_Nm",
    "dtau_max_Nm",
    "tau_hf_frac",
    "tau_hf_p2p_Nm",
    "tau_p2p_Nm",
    "tau_peak_Nm",
    "sat_time_s",
)


def test_circle_metrics_is_a_flat_json_safe_dict(rng):
    log = make_log(3.0)
    log["tau"] = rng.standard_normal(log["tau"].shape)
    log["F_eI"][:, 1] = 0.0  # never settles -> None
    out = metrics.circle_metrics(log)
    expected = set(CIRCLE_KEYS)
    for name in PER_JOINT:
        expected |= {f"{name}_{j}" for j in metrics.JOINT_NAMES} | {f"{name}_max"}
    expected |= {f"q_limit_margin_rad_{j}" for j in metrics.JOINT_NAMES}
    assert set(out) == expected
    assert all(v is None or type(v) is float for v in out.values())
    assert out["fI_settling_time_s"] is None
    assert json.loads(json.dumps(out, allow_nan=False)) == out


def test_circle_metrics_accepts_a_logs_object():
    class Logs:
        def __init__(self, arrays):
            self.arrays = arrays

    log = make_log(1.0)
    assert metrics.circle_metrics(Logs(log)) == metrics.circle_metrics(log)


def test_disturbance_metrics_of_a_known_offset():
    log = make_log(6.0)
    t = log["t"]
    j = 1
    log["q_d"][:, j] = np.sin(t)
    log["v_d"][:, j] = np.cos(t)
    log["q"][:, j] = np.sin(t) - np.where(t < 2.5, 0.5, 0.01)  # large error only before 2.5 s
    log["v"][:, j] = np.cos(t) + 0.02
    k = np.arange(t.size)
    log["tau"][:, j] = 10.0 * np.sin(t) + 3.0 * (-1.0) ** (k // 10)  # 50 Hz square chatter
    log["V"] = np.exp(-t)
    out = metrics.disturbance_metrics(log, joint=j, after=2.5)
    assert out["joint"] == 1.0
    assert out["q_err_rms_after_rad"] == pytest.approx(0.01)
    assert out["q_err_max_after_rad"] == pytest.approx(0.01)
    assert out["q_err_rms_rad"] > 0.1
    assert out["v_err_rms_after_rad_s"] == pytest.approx(0.02)
    assert out["dtau_max_Nm"] == pytest.approx(6.0, abs=0.02)
    assert out["tau_hf_frac"] > 0.3
    assert out["tau_hf_p2p_Nm"] == pytest.approx(6.0, rel=0.03)
    assert out["V_final"] == pytest.approx(math.exp(-t[-1]))
    assert out["V_max_after"] == pytest.approx(math.exp(-2.5), rel=1e-3)
    assert all(v is None or type(v) is float for v in out.values())
    json.dumps(out, allow_nan=False)


def test_disturbance_metrics_without_v():
    out = metrics.disturbance_metrics(make_log(4.0))
    assert out["V_final"] is None and out["V_max_after"] is None
    assert out["q_err_rms_after_rad"] == 0.0


# ------------------------------------------------------------------------------ bad input


def test_missing_key_is_named():
    log = make_log(1.0)
    del log["F_eId"]
    with pytest.raises(ValueError, match="'F_eId'"):
        metrics.circle_metrics(log)
    with pytest.raises(ValueError, match="'t'"):
        metrics.circle_metrics({"q": np.zeros((3, 14))})


def test_wrong_shape_names_array_and_expected_shape():
    log = make_log(1.0)
    log["tau"] = np.zeros((log["t"].size, 7))
    with pytest.raises(ValueError, match=r"'tau' has shape \(1000, 7\); expected \(N, 14\)"):
        metrics.circle_metrics(log)
    log = make_log(1.0)
    log["p_obj"] = np.zeros((10, 3))
    with pytest.raises(ValueError, match=r"'p_obj'.*expected \(N, 3\) with N = len\(t\) = 1000"):
        metrics.object_tracking_metrics(log)


def test_bad_time_vector():
    log = make_log(1.0)
    log["t"] = log["t"][::-1].copy()
    with pytest.raises(ValueError, match="strictly increasing"):
        metrics.circle_metrics(log)
    with pytest.raises(ValueError, match=r"'t' has shape"):
        metrics.time_vector({"t": np.zeros((3, 2))})


def test_bad_windows_and_indices():
    log = make_log(1.0)
    with pytest.raises(ValueError, match="after=5"):
        metrics.circle_metrics(log, after=5.0)
    with pytest.raises(ValueError, match="transient=2"):
        metrics.torque_metrics(log, transient=2.0)
    with pytest.raises(ValueError, match="joint must be"):
        metrics.disturbance_metrics(log, joint=14)
    with pytest.raises(ValueError, match="component must be"):
        metrics.internal_force_metrics(log, component=12)
    with pytest.raises(ValueError, match="mapping"):
        metrics.circle_metrics([1, 2, 3])


def test_disturbance_metrics_report_every_joint():
    """A constant error 0.01 (j + 1) rad on joint j after 2.5 s (0.5 rad before): every joint's
    RMS and max after 2.5 s is its own, and the worst is B7's (index 13)."""
    log = make_log(5.0)
    t = log["t"]
    errors = 0.01 * (np.arange(14) + 1)
    log["q_d"][:] = np.where(t[:, None] >= 2.5, errors, 0.5)
    out = metrics.disturbance_metrics(log, joint=1, after=2.5)
    for j, name in enumerate(metrics.JOINT_NAMES):
        assert out[f"q_err_rms_after_rad_{name}"] == pytest.approx(errors[j])
        assert out[f"q_err_max_after_rad_{name}"] == pytest.approx(errors[j])
    assert out["q_err_rms_after_rad"] == pytest.approx(errors[1])
    assert out["q_err_worst_index"] == 13
    assert out["q_err_rms_after_rad_worst"] == pytest.approx(0.14)
    json.dumps(out, allow_nan=False)

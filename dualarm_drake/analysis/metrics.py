"""Pure functions of log arrays: tracking, internal-force settling, chattering, saturation.

Every function takes the log ``arrays`` (a mapping of name -> numpy array, sampled at the control
period; a ``Logs`` object with an ``.arrays`` attribute is accepted too) and returns numbers or
arrays; nothing here simulates or touches files. Layout of the arrays:

- ``t`` (N) [s]; ``q``, ``v``, ``tau``, ``q_d``, ``v_d`` (N x N_Q: arm A's joints, then arm B);
- ``p_obj``, ``p_obj_d`` (N x 3) [m]; optional ``rot_err`` (N x 3) [rad], the object orientation
  error as a rotation vector;
- ``F_eI``, ``F_eId`` (N x N_WRENCH) [N, N m]: measured and desired internal force, arm A then B;
- disturbance runs also ``f_d`` (N x 3) and ``V`` (N).

``circle_metrics`` and ``disturbance_metrics`` collect the scores of one run as a flat dict of
floats in which a number that does not exist (never settled, not finite) is ``None``, so that the
dict is JSON-safe (``json.dumps`` never sees NaN or inf).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from dualarm_drake.robot.iiwa import EFFORT_LIMITS_14, JOINT_NAMES, POSITION_LIMITS_14
from dualarm_drake.robot.layouts import N_Q, N_WRENCH

N_JOINTS = N_Q
"""Columns of the joint arrays: the scores use the iiwa14's limits and names, so the
iiwa14 pair's joint count."""
CHATTER_CUTOFF_HZ = 10.0
CHATTER_STEP_NM = 1.0
"""A tick-to-tick torque step [N m] this large is chatter: visible on the scale of the paper's
Fig. 9 and two decades above the smooth law's steady step. The report's Fig. 9 row, the
comparison's tuning rule and the robustness study's success criterion use this one line."""
SATURATION_FRACTION = 0.999
SETTLING_TOLERANCE = 0.05
DEFAULT_TRANSIENT_S = 0.2

Arrays = Mapping[str, np.ndarray]


# --------------------------------------------------------------------------------- validation


def _as_arrays(arrays) -> Arrays:
    """Accept a mapping of arrays or an object with an ``.arrays`` mapping (``Logs``)."""
    inner = getattr(arrays, "arrays", arrays)
    if not isinstance(inner, Mapping):
        raise ValueError(f"expected a mapping of log arrays, got {type(arrays).__name__}")
    return inner


def time_vector(arrays) -> np.ndarray:
    """The sample times ``t`` (1-D, at least 2 samples, strictly increasing) [s]."""
    arrays = _as_arrays(arrays)
    if "t" not in arrays:
        raise ValueError("log arrays have no key 't' (sample times)")
    t = np.asarray(arrays["t"], dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"array 't' has shape {t.shape}; expected (N,) with N >= 2")
    if not np.all(np.diff(t) > 0):
        raise ValueError("array 't' must be strictly increasing")
    return t


def get_array(arrays, key: str, cols: int | None = None) -> np.ndarray:
    """``arrays[key]`` as float, checked to be (N,) if ``cols`` is None else (N, cols).

    N is ``len(arrays['t'])``. Raises ValueError naming the key or the array and its shapes.
    """
    arrays = _as_arrays(arrays)
    n = time_vector(arrays).size
    if key not in arrays:
        raise ValueError(f"log arrays have no key {key!r} (keys: {sorted(arrays)})")
    a = np.asarray(arrays[key], dtype=float)
    expected = (n,) if cols is None else (n, cols)
    if a.shape != expected:
        want = "(N,)" if cols is None else f"(N, {cols})"
        raise ValueError(
            f"array {key!r} has shape {a.shape}; expected {want} with N = len(t) = {n}"
        )
    return a


def check_joint(joint: int) -> int:
    """``joint`` as an int in 0..N_JOINTS - 1 (0 = A1, N_ARM = B1); ValueError otherwise."""
    if not isinstance(joint, (int, np.integer)) or not 0 <= joint < N_JOINTS:
        raise ValueError(f"joint must be an index in 0..{N_JOINTS - 1} (0 = A1), got {joint!r}")
    return int(joint)


def _after_mask(t: np.ndarray, after: float, what: str = "after") -> np.ndarray:
    """Boolean mask ``t >= after``; ValueError if it leaves fewer than 2 samples."""
    mask = t >= after
    if np.count_nonzero(mask) < 2:
        raise ValueError(
            f"{what}={after:g} s leaves fewer than 2 samples (log runs {t[0]:g}..{t[-1]:g} s)"
        )
    return mask


def json_float(x) -> float | None:
    """``float(x)`` if finite, else None (JSON has no NaN or inf)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _rms(x: np.ndarray, axis=None) -> np.ndarray | float:
    """Root mean square ``sqrt(mean(x**2))``."""
    return np.sqrt(np.mean(np.square(x), axis=axis))


def sample_durations(t: np.ndarray) -> np.ndarray:
    """Duration each sample holds (zero-order hold): ``t[k+1] - t[k]``, the last one repeated."""
    dt = np.diff(t)
    return np.append(dt, dt[-1])


# --------------------------------------------------------------------------------- tracking


def position_error_norm(arrays) -> np.ndarray:
    """Object position error ``||p_obj_d - p_obj||_2`` per sample (N) [m]."""
    return np.linalg.norm(get_array(arrays, "p_obj_d", 3) - get_array(arrays, "p_obj", 3), axis=1)


def orientation_error_norm(arrays) -> np.ndarray | None:
    """Object orientation error ``||rot_err||_2`` per sample (N) [rad], None without rot_err."""
    if "rot_err" not in _as_arrays(arrays):
        return None
    return np.linalg.norm(get_array(arrays, "rot_err", 3), axis=1)


def error_stats(t: np.ndarray, e: np.ndarray, after: float, prefix: str, unit: str) -> dict:
    """RMS and max of a non-negative error ``e`` over the whole run and over ``t >= after``.

    Keys ``{prefix}_rms_{unit}``, ``{prefix}_max_{unit}``, ``{prefix}_rms_after_{unit}``,
    ``{prefix}_max_after_{unit}``; RMS = ``sqrt(mean(e**2))`` over the samples.
    """
    m = _after_mask(t, after)
    return {
        f"{prefix}_rms_{unit}": json_float(_rms(e)),
        f"{prefix}_max_{unit}": json_float(np.max(e)),
        f"{prefix}_rms_after_{unit}": json_float(_rms(e[m])),
        f"{prefix}_max_after_{unit}": json_float(np.max(e[m])),
    }


def object_tracking_metrics(arrays, after: float = 0.5) -> dict:
    """Object position error ``||p_obj_d - p_obj||`` [m] and, when ``rot_err`` is logged,
    orientation error ``||rot_err||`` [rad]: RMS and max, whole run and ``t >= after``.

    Keys ``pos_err_{rms,max,rms_after,max_after}_m`` and ``rot_err_..._rad`` (the latter None
    when ``rot_err`` is absent).
    """
    t = time_vector(arrays)
    out = error_stats(t, position_error_norm(arrays), after, "pos_err", "m")
    rot = orientation_error_norm(arrays)
    if rot is None:
        out.update({f"rot_err_{k}_rad": None for k in ("rms", "max", "rms_after", "max_after")})
    else:
        out.update(error_stats(t, rot, after, "rot_err", "rad"))
    return out


# --------------------------------------------------------------------------------- settling


def settling_index(
    y: np.ndarray, target: np.ndarray | float, rel_tol: float = SETTLING_TOLERANCE
) -> int | None:
    """Index k* of the first sample after which ``y`` stays inside the band until the end.

    Band: ``|y_k - target_k| <= rel_tol * |target_k|`` (``target`` scalar or per sample).
    k* = (last index outside the band) + 1, 0 if never outside, None if the last sample is
    outside (never settles).
    """
    y = np.asarray(y, dtype=float)
    target = np.broadcast_to(np.asarray(target, dtype=float), y.shape)
    if not np.any(target != 0):
        raise ValueError("settling band is relative to the target, which is zero everywhere")
    outside = ~(np.abs(y - target) <= rel_tol * np.abs(target))  # NaN counts as outside
    idx = np.flatnonzero(outside)
    if idx.size == 0:
        return 0
    if idx[-1] == y.size - 1:
        return None
    return int(idx[-1] + 1)


def settling_time(
    t: np.ndarray, y: np.ndarray, target: np.ndarray | float, rel_tol: float = SETTLING_TOLERANCE
) -> float:
    """Settling time ``t[k*]`` [s, log clock] of ``settling_index``; ``inf`` if never settled."""
    k = settling_index(y, target, rel_tol)
    return math.inf if k is None else float(t[k])


def internal_force_metrics(arrays, component: int = 1, rel_tol: float = SETTLING_TOLERANCE) -> dict:
    """Settling of the internal force ``F_eI[:, component]`` to ``F_eId[:, component]``.

    ``component`` indexes F_eI's N_WRENCH entries (default 1 = arm A, y). With e = F_eI - F_eId:

    - ``fI_settling_time_s``: ``t[k*]``, the first time after which ``|e| <= rel_tol |F_eId|``
      holds until the end (None if the last sample is outside the band);
    - ``fI_err_rms_after_settling_N``, ``fI_err_max_after_settling_N``: RMS and max of ``|e|``
      over ``k >= k*`` (None if never settled);
    - ``fI_final_N`` = F_eI at the last sample, ``fI_target_N`` = F_eId at the last sample.
    """
    if not isinstance(component, (int, np.integer)) or not 0 <= component < N_WRENCH:
        raise ValueError(f"component must be an index in 0..{N_WRENCH - 1}, got {component!r}")
    t = time_vector(arrays)
    y = get_array(arrays, "F_eI", N_WRENCH)[:, component]
    y_d = get_array(arrays, "F_eId", N_WRENCH)[:, component]
    k = settling_index(y, y_d, rel_tol)
    e = np.abs(y - y_d)
    return {
        "fI_settling_time_s": None if k is None else json_float(t[k]),
        "fI_err_rms_after_settling_N": None if k is None else json_float(_rms(e[k:])),
        "fI_err_max_after_settling_N": None if k is None else json_float(np.max(e[k:])),
        "fI_final_N": json_float(y[-1]),
        "fI_target_N": json_float(y_d[-1]),
    }


# --------------------------------------------------------------------------------- torque


def torque_steps(t: np.ndarray, tau: np.ndarray, transient: float = DEFAULT_TRANSIENT_S):
    """Tick-to-tick torque changes ``dtau_k = tau_k - tau_{k-1}`` for samples ``t >= transient``.

    Both samples of each difference lie in the window. Shape (M - 1,) or (M - 1, J).
    """
    return np.diff(tau[_after_mask(t, transient, "transient")], axis=0)


def chatter_rms(t: np.ndarray, tau: np.ndarray, transient: float = DEFAULT_TRANSIENT_S):
    """RMS of the tick-to-tick change: ``sqrt(mean(dtau_k**2))`` over ``t >= transient`` [N m]."""
    return _rms(torque_steps(t, tau, transient), axis=0)


def chatter_max(t: np.ndarray, tau: np.ndarray, transient: float = DEFAULT_TRANSIENT_S):
    """Largest tick-to-tick change ``max_k |dtau_k|`` over ``t >= transient`` [N m]."""
    return np.max(np.abs(torque_steps(t, tau, transient)), axis=0)


def _detrended_window(t: np.ndarray, tau: np.ndarray, transient: float):
    """Samples ``t >= transient`` minus their least-squares line (per column); dt; window t."""
    m = _after_mask(t, transient, "transient")
    tw, x = t[m], tau[m]
    dt = float(np.median(np.diff(tw)))
    basis = np.column_stack([np.ones_like(tw), tw - tw[0]])
    coef, *_ = np.linalg.lstsq(basis, x, rcond=None)
    x = x - basis @ coef
    # Round-off of an exactly linear torque is no chattering.
    scale = np.max(np.abs(tau[m]), axis=0) + 1.0
    x = np.where(np.max(np.abs(x), axis=0) <= 1e-12 * scale, 0.0, x)
    return x, dt, tw


def _even_spectrum(x: np.ndarray, dt: float):
    """Real FFT of the even extension ``[x, x reversed]`` (length 2n) and its frequencies."""
    y = np.concatenate([x, x[::-1]], axis=0)
    return np.fft.rfft(y, axis=0), np.fft.rfftfreq(y.shape[0], dt)


def high_frequency_power_fraction(
    t: np.ndarray,
    tau: np.ndarray,
    transient: float = DEFAULT_TRANSIENT_S,
    cutoff_hz: float = CHATTER_CUTOFF_HZ,
):
    """Fraction of the power of ``tau`` above ``cutoff_hz`` (in [0, 1]) after ``transient``.

    The window ``t >= transient`` is linearly detrended (least squares), extended evenly
    (``[x, x reversed]``, so the periodic extension has no jump: no leakage from the window's
    ends) and transformed with the real FFT (uniform sampling at the median period assumed).
    The one-sided power ``w_f |X_f|**2`` (w = 2, 1 at DC and Nyquist) summed over
    ``f > cutoff_hz`` is divided by its sum over all f. Zero power (constant or linear torque)
    gives 0.
    """
    x, dt, _ = _detrended_window(t, tau, transient)
    spec, freqs = _even_spectrum(x, dt)
    w = np.full(freqs.shape, 2.0)
    w[0] = w[-1] = 1.0  # the extension has even length: the last bin is Nyquist
    power = (w * np.abs(spec).T ** 2).T
    total = power.sum(axis=0)
    high = power[freqs > cutoff_hz].sum(axis=0)
    frac = np.where(total > 0, high / np.where(total > 0, total, 1.0), 0.0)
    return frac if np.ndim(frac) else float(frac)


def high_frequency_peak_to_peak(
    t: np.ndarray,
    tau: np.ndarray,
    transient: float = DEFAULT_TRANSIENT_S,
    cutoff_hz: float = CHATTER_CUTOFF_HZ,
):
    """Peak-to-peak [N m] of the part of ``tau`` above ``cutoff_hz`` after ``transient``.

    Same detrended, evenly extended window and FFT as ``high_frequency_power_fraction``; bins
    ``f <= cutoff_hz`` are zeroed and the inverse FFT taken (an ideal high-pass). ``max - min``
    of it over the window, without ``2 / cutoff_hz`` s at each end (the filter's ringing) when
    the window is longer than three times that: the chattering amplitude.
    """
    x, dt, tw = _detrended_window(t, tau, transient)
    n = x.shape[0]
    spec, freqs = _even_spectrum(x, dt)
    spec[freqs <= cutoff_hz] = 0.0
    hf = np.fft.irfft(spec, n=2 * n, axis=0)[:n]
    edge = 2.0 / cutoff_hz
    if tw[-1] - tw[0] > 3 * edge:
        hf = hf[(tw >= tw[0] + edge) & (tw <= tw[-1] - edge)]
    return np.ptp(hf, axis=0)


def peak_to_peak(t: np.ndarray, tau: np.ndarray, transient: float = DEFAULT_TRANSIENT_S):
    """``max - min`` of ``tau`` over ``t >= transient`` [N m]."""
    return np.ptp(tau[_after_mask(t, transient, "transient")], axis=0)


def time_at_limit(
    t: np.ndarray,
    tau: np.ndarray,
    limits: np.ndarray,
    after: float | None = None,
    fraction: float = SATURATION_FRACTION,
):
    """Seconds per joint with ``|tau| >= fraction * limit`` (zero-order hold sample durations).

    Each sample k counts ``t[k+1] - t[k]`` (the last sample repeats the previous period);
    only samples ``t >= after`` count if ``after`` is given.
    """
    at_limit = (np.abs(tau) >= fraction * np.asarray(limits, dtype=float)).astype(float)
    dur = sample_durations(t)
    if after is not None:
        dur = np.where(t >= after, dur, 0.0)
    return dur @ at_limit if at_limit.ndim == 2 else float(dur @ at_limit)


def joint_limit_margin(q: np.ndarray, limits: np.ndarray = POSITION_LIMITS_14) -> np.ndarray:
    """Smallest margin per joint over the run: ``min_k (limit_j - |q_kj|)`` [rad]."""
    return np.min(np.asarray(limits, dtype=float) - np.abs(q), axis=0)


def torque_metrics(arrays, transient: float = DEFAULT_TRANSIENT_S) -> dict:
    """Per-joint torque scores (suffix = joint name A1..B7) and their worst over joints.

    Per joint j (``tau`` N x N_JOINTS, windows ``t >= transient`` unless said otherwise):
    ``dtau_rms_Nm_j`` (``chatter_rms``), ``dtau_max_Nm_j`` (``chatter_max``),
    ``tau_hf_frac_j`` (``high_frequency_power_fraction``, > 10 Hz),
    ``tau_hf_p2p_Nm_j`` (``high_frequency_peak_to_peak``), ``tau_p2p_Nm_j`` (``peak_to_peak``),
    ``tau_peak_Nm_j`` = ``max |tau|`` over the whole run, ``sat_time_s_j`` = seconds at
    ``|tau| >= 0.999 * effort limit`` over the whole run. Summaries: the max over joints of each
    (``..._max``), ``sat_time_total_s`` (sum over joints, whole run) and
    ``sat_time_total_after_transient_s`` (sum over joints, ``t >= transient``).
    """
    t = time_vector(arrays)
    tau = get_array(arrays, "tau", N_JOINTS)
    per_joint = {
        "dtau_rms_Nm": chatter_rms(t, tau, transient),
        "dtau_max_Nm": chatter_max(t, tau, transient),
        "tau_hf_frac": high_frequency_power_fraction(t, tau, transient),
        "tau_hf_p2p_Nm": high_frequency_peak_to_peak(t, tau, transient),
        "tau_p2p_Nm": peak_to_peak(t, tau, transient),
        "tau_peak_Nm": np.max(np.abs(tau), axis=0),
        "sat_time_s": time_at_limit(t, tau, EFFORT_LIMITS_14),
    }
    out: dict[str, float | None] = {}
    for name, values in per_joint.items():
        out.update({f"{name}_{j}": json_float(v) for j, v in zip(JOINT_NAMES, values, strict=True)})
        out[f"{name}_max"] = json_float(np.max(values))
    out["sat_time_total_s"] = json_float(np.sum(per_joint["sat_time_s"]))
    out["sat_time_total_after_transient_s"] = json_float(
        np.sum(time_at_limit(t, tau, EFFORT_LIMITS_14, after=transient))
    )
    return out


# --------------------------------------------------------------------------------- experiments


def circle_metrics(
    arrays, after: float = 0.5, transient: float = DEFAULT_TRANSIENT_S, component: int = 1
) -> dict:
    """All scores of a circle-transport run (Figs. 8-16) as a flat JSON-safe dict.

    ``object_tracking_metrics(after)`` + ``internal_force_metrics(component)`` +
    ``torque_metrics(transient)`` + ``q_limit_margin_min_rad`` (min over joints and samples of
    ``limit - |q|``) and per joint ``q_limit_margin_rad_{A1..B7}``, plus the settings
    ``after_s``, ``transient_s``, ``duration_s`` (= t[-1] - t[0]).
    """
    t = time_vector(arrays)
    out: dict[str, float | None] = {
        "after_s": float(after),
        "transient_s": float(transient),
        "duration_s": float(t[-1] - t[0]),
    }
    out.update(object_tracking_metrics(arrays, after))
    out.update(internal_force_metrics(arrays, component))
    out.update(torque_metrics(arrays, transient))
    margin = joint_limit_margin(get_array(arrays, "q", N_JOINTS))
    for name, value in zip(JOINT_NAMES, margin, strict=True):
        out[f"q_limit_margin_rad_{name}"] = json_float(value)
    out["q_limit_margin_min_rad"] = json_float(np.min(margin))
    return out


def disturbance_metrics(
    arrays, joint: int = 1, after: float = 2.5, transient: float | None = None
) -> dict:
    """Scores of the joint-sine disturbance test (Figs. 17-19) for one joint, flat JSON-safe.

    ``joint`` indexes the pair's joints (1 = joint 2 of arm A). With e_q = q_d - q, e_v = v_d - v:
    ``q_err_rms_after_rad``, ``q_err_max_after_rad`` (RMS, max |e_q| over ``t >= after``),
    ``v_err_rms_after_rad_s``, ``v_err_max_after_rad_s`` (same for e_v), ``q_err_rms_rad`` and
    ``v_err_rms_rad_s`` (whole run); torque of that joint over ``t >= transient`` (default
    ``after``): ``dtau_rms_Nm``, ``dtau_max_Nm``, ``tau_hf_frac``, ``tau_hf_p2p_Nm``,
    ``tau_p2p_Nm`` (definitions as in ``torque_metrics``); ``tau_peak_Nm`` and ``sat_time_s``
    over the whole run; ``V_max_after`` and ``V_final`` when ``V`` is logged (else None);
    the settings ``joint``, ``after_s``, ``transient_s``; and every joint's error
    (``all_joint_errors``).
    """
    j = check_joint(joint)
    transient = after if transient is None else transient
    t = time_vector(arrays)
    m = _after_mask(t, after)
    e_q = get_array(arrays, "q_d", N_JOINTS)[:, j] - get_array(arrays, "q", N_JOINTS)[:, j]
    e_v = get_array(arrays, "v_d", N_JOINTS)[:, j] - get_array(arrays, "v", N_JOINTS)[:, j]
    tau = get_array(arrays, "tau", N_JOINTS)[:, j]
    out: dict[str, float | None] = {
        "joint": float(j),
        "after_s": float(after),
        "transient_s": float(transient),
        "q_err_rms_rad": _rms(e_q),
        "q_err_rms_after_rad": _rms(e_q[m]),
        "q_err_max_after_rad": np.max(np.abs(e_q[m])),
        "v_err_rms_rad_s": _rms(e_v),
        "v_err_rms_after_rad_s": _rms(e_v[m]),
        "v_err_max_after_rad_s": np.max(np.abs(e_v[m])),
        "dtau_rms_Nm": chatter_rms(t, tau, transient),
        "dtau_max_Nm": chatter_max(t, tau, transient),
        "tau_hf_frac": high_frequency_power_fraction(t, tau, transient),
        "tau_hf_p2p_Nm": high_frequency_peak_to_peak(t, tau, transient),
        "tau_p2p_Nm": peak_to_peak(t, tau, transient),
        "tau_peak_Nm": np.max(np.abs(tau)),
        "sat_time_s": time_at_limit(t, tau, EFFORT_LIMITS_14[j]),
        "V_max_after": None,
        "V_final": None,
    }
    if "V" in _as_arrays(arrays):
        V = get_array(arrays, "V")
        out["V_max_after"], out["V_final"] = np.max(V[m]), V[-1]
    out.update(all_joint_errors(arrays, after))
    return {k: json_float(v) for k, v in out.items()}


def all_joint_errors(arrays, after: float = 2.5) -> dict:
    """Every joint's tracking error over ``t >= after`` (the disturbance test, Figs. 17-18).

    Per joint j (suffix A1..B7), with e_q = q_d - q: ``q_err_rms_after_rad_j``,
    ``q_err_max_after_rad_j`` (RMS and max |e_q|), ``v_err_rms_after_rad_s_j``; and the
    worst over joints ``q_err_rms_after_rad_worst``, ``q_err_max_after_rad_worst`` and the
    index (0-13) of the joint with the largest RMS error, ``q_err_worst_index``.
    """
    t = time_vector(arrays)
    m = _after_mask(t, after)
    e_q = get_array(arrays, "q_d", N_JOINTS)[m] - get_array(arrays, "q", N_JOINTS)[m]
    e_v = get_array(arrays, "v_d", N_JOINTS)[m] - get_array(arrays, "v", N_JOINTS)[m]
    rms, mx, v_rms = _rms(e_q, axis=0), np.max(np.abs(e_q), axis=0), _rms(e_v, axis=0)
    out: dict = {}
    for j, name in enumerate(JOINT_NAMES):
        out[f"q_err_rms_after_rad_{name}"] = json_float(rms[j])
        out[f"q_err_max_after_rad_{name}"] = json_float(mx[j])
        out[f"v_err_rms_after_rad_s_{name}"] = json_float(v_rms[j])
    worst = int(np.argmax(rms))
    out["q_err_rms_after_rad_worst"] = json_float(rms[worst])
    out["q_err_max_after_rad_worst"] = json_float(np.max(mx))
    out["q_err_worst_index"] = worst
    return out

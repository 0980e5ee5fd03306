"""The C core's two configuration structs, from the same dataclasses (and so the same TOML
files) the Python controller is built from: filled in memory for the host library, or written
as a header (``hstv_calibration.h``) for an ECU build."""

from __future__ import annotations

from hstv_hil.control.calibration import SLIP_MAP_MAX_POINTS, Calibration
from hstv_hil.control.controller import ControllerConfig
from hstv_hil.control.laws import LAW_NAMES

MAX_FORWARD_GEARS = 7  # HSTV_MAX_FORWARD_GEARS in hstv_controller.h
SLIP_MAPS = 8  # HSTV_SLIP_MAPS: forward gear g at [g - 1], R at the last slot

Value = float | int | list[float] | list[int]


def _slip_map_fields(cal: Calibration) -> dict[str, Value]:
    """The slip map in the C core's fixed arrays: gear g's at [g - 1], R's in the last slot,
    unused points 0."""
    n = SLIP_MAP_MAX_POINTS
    speeds, curvatures = [0] * SLIP_MAPS, [0] * SLIP_MAPS
    v_axis, k_axis = [0.0] * (SLIP_MAPS * n), [0.0] * (SLIP_MAPS * n)
    table = [0.0] * (SLIP_MAPS * n * n)
    for m in cal.slip_map:
        g = SLIP_MAPS - 1 if m.gear == "R" else int(m.gear) - 1
        speeds[g], curvatures[g] = len(m.speed_m_s), len(m.curvature_1_m)
        v_axis[g * n : g * n + len(m.speed_m_s)] = m.speed_m_s
        k_axis[g * n : g * n + len(m.curvature_1_m)] = m.curvature_1_m
        table[g * n * n : g * n * n + len(m.correction)] = m.correction
    return {
        "slip_speeds": speeds,
        "slip_curvatures": curvatures,
        "slip_speed_m_s": v_axis,
        "slip_curvature_1_m": k_axis,
        "slip_map": table,
    }


def calibration_fields(cal: Calibration) -> dict[str, Value]:
    if len(cal.forward_ratios) > MAX_FORWARD_GEARS:
        raise ValueError(f"{len(cal.forward_ratios)} forward gears: the C core takes 7")
    ratios = list(cal.forward_ratios) + [0.0] * (MAX_FORWARD_GEARS - len(cal.forward_ratios))
    return {
        "track_gauge_m": cal.track_gauge_m,
        "track_base_m": cal.track_base_m,
        "drive_wheel_radius_m": cal.drive_wheel_radius_m,
        "planetary_k": cal.planetary_k,
        "final_drive_ratio": cal.final_drive_ratio,
        "forward_gears": len(cal.forward_ratios),
        "forward_ratios": ratios,
        "reverse_ratio": cal.reverse_ratio,
        "pto_ratio": cal.pto_ratio,
        "add_ratio": cal.add_ratio,
        "pump_displacement_cm3": cal.pump_displacement_cm3,
        "motor_displacement_cm3": cal.motor_displacement_cm3,
        "pump_volumetric_efficiency": cal.pump_volumetric_efficiency,
        "motor_volumetric_efficiency": cal.motor_volumetric_efficiency,
        "slip_correction": cal.slip_correction,
        **_slip_map_fields(cal),
    }


def config_fields(config: ControllerConfig) -> dict[str, Value]:
    law, loop, faults, fb = config.law, config.speed_loop, config.faults, config.feedback
    return {
        "law": LAW_NAMES.index(law.name),
        "alpha_max_deg": law.alpha_max_deg,
        "dead_zone_deg": law.dead_zone_deg,
        "k_max_1_m": law.k_max_1_m,
        "centre_to_lock_ratio": law.centre_to_lock_ratio,
        "lateral_accel_max_m_s2": law.lateral_accel_max_m_s2,
        "hard_link_h_at_lock": law.hard_link_h_at_lock,
        "proportional_gain": loop.proportional_gain,
        "integral_gain_1_s": loop.integral_gain_1_s,
        "integral_limit": loop.integral_limit,
        "h_rate_limit_per_s": loop.h_rate_limit_per_s,
        "min_engine_rad_s": loop.min_engine_rad_s,
        "pivot_speed_limit_m_s": config.pivot.speed_limit_m_s,
        "pivot_yaw_rate_max_rad_s": config.pivot.yaw_rate_max_rad_s,
        "emergency_h_at_lock": config.emergency.h_at_lock,
        "wheel_speed_max_rad_s": faults.wheel_speed_max_rad_s,
        "engine_speed_max_rad_s": faults.engine_speed_max_rad_s,
        "engine_speed_min_rad_s": faults.engine_speed_min_rad_s,
        "debounce_ticks": faults.debounce_ticks,
        "stuck_time_s": faults.stuck_time_s,
        "stuck_other_change_rad_s": faults.stuck_other_change_rad_s,
        "implausible_margin": faults.implausible_margin,
        "implausible_offset_rad_s": faults.implausible_offset_rad_s,
        "implausible_time_s": faults.implausible_time_s,
        "recovery_time_s": faults.recovery_time_s,
        "feedback_enabled": int(fb.enabled),
        "fb_integral_gain_1_s": fb.integral_gain_1_s,
        "fb_min_speed_m_s": fb.min_speed_m_s,
        "fb_min_curvature_1_m": fb.min_curvature_1_m,
        "fb_adapt_tracking_tolerance": fb.adapt_tracking_tolerance,
        "fb_correction_min": fb.correction_min,
        "fb_correction_max": fb.correction_max,
        "stopped_below_rad_s": config.anti_stall.stopped_below_rad_s,
        "full_authority_rad_s": config.anti_stall.full_authority_rad_s,
    }


def _c(value: Value) -> str:
    if isinstance(value, list):
        return "{" + ", ".join(_c(v) for v in value) + "}"
    if isinstance(value, int):
        return str(value)
    return repr(float(value))  # the shortest text that reads back as the same double


def calibration_header(config: ControllerConfig, cal: Calibration, source: str) -> str:
    """``hstv_calibration.h``: the two structs as constants, exact to the last bit."""
    lines = [
        f"/* Generated by hstv-hil from {source}: do not edit (`hstv-hil firmware export`). */",
        "#ifndef HSTV_CALIBRATION_H",
        "#define HSTV_CALIBRATION_H",
        '#include "hstv_controller.h"',
        "",
        "static const hstv_calibration_t HSTV_CALIBRATION = {",
    ]
    lines += [f"    .{k} = {_c(v)}," for k, v in calibration_fields(cal).items()]
    lines += ["};", "", "static const hstv_config_t HSTV_CONFIG = {"]
    lines += [f"    .{k} = {_c(v)}," for k, v in config_fields(config).items()]
    lines += ["};", "", "#endif", ""]
    return "\n".join(lines)

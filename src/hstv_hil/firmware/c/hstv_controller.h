/* The curvilinear-motion controller of hstv-hil (src/hstv_hil/control/) in portable C99.
 *
 * One state struct, no heap, no recursion, no globals, no platform calls: call
 * hstv_controller_init() once with the calibration and the controller configuration, then
 * hstv_controller_step() every 10 ms with the measurements; it returns the command.
 * docs/ecu.md maps every function here to its Python original, which it follows operation
 * by operation so that the two agree bit for bit (tests/firmware/test_back_to_back.py).
 */
#ifndef HSTV_CONTROLLER_H
#define HSTV_CONTROLLER_H

#define HSTV_MAX_FORWARD_GEARS 7
#define HSTV_SLIP_MAP_MAX_POINTS 8 /* per axis */
#define HSTV_SLIP_MAPS 8 /* forward gear g at [g - 1], R at [HSTV_SLIP_MAPS - 1] */
#define HSTV_TASK_PERIOD_S 0.01

/* Modes (the DBC's ECU_Command.Mode) and faults (ECU_Command.Fault). */
enum hstv_mode { HSTV_STRAIGHT = 0, HSTV_TRN_DEFAULT = 1, HSTV_TRN_B2 = 2, HSTV_TRN_EMERGENCY = 3 };
enum hstv_fault {
    HSTV_FAULT_NONE = 0,
    HSTV_WHEEL_LEFT_MISSING = 1,
    HSTV_WHEEL_RIGHT_MISSING = 2,
    HSTV_WHEEL_LEFT_OUT_OF_RANGE = 3,
    HSTV_WHEEL_RIGHT_OUT_OF_RANGE = 4,
    HSTV_WHEEL_LEFT_STUCK = 5,
    HSTV_WHEEL_RIGHT_STUCK = 6,
    HSTV_WHEEL_SPEEDS_IMPLAUSIBLE = 7,
    HSTV_ENGINE_MISSING = 8,
    HSTV_ENGINE_OUT_OF_RANGE = 9,
    HSTV_SENSOR_FRAMES_TIMEOUT = 10,
    HSTV_GEAR_UNKNOWN = 11
};
/* Validity bits of hstv_measurements_t.sensor_ok (the DBC's *Valid signals). */
enum { HSTV_OK_WHEEL_LEFT = 1, HSTV_OK_WHEEL_RIGHT = 2, HSTV_OK_ENGINE = 4, HSTV_OK_GYRO = 8 };
enum hstv_law { HSTV_LAW_LINEAR = 0, HSTV_LAW_PROGRESSIVE = 1, HSTV_LAW_SPEED_LIMITED = 2,
                HSTV_LAW_HARD_LINK = 3 };

typedef struct {
    double track_gauge_m, track_base_m, drive_wheel_radius_m, planetary_k, final_drive_ratio;
    int forward_gears; /* 1 .. HSTV_MAX_FORWARD_GEARS */
    double forward_ratios[HSTV_MAX_FORWARD_GEARS];
    double reverse_ratio, pto_ratio, add_ratio, pump_displacement_cm3, motor_displacement_cm3;
    double pump_volumetric_efficiency, motor_volumetric_efficiency, slip_correction;
    /* slip map (Calibration.slip_map), per gear (forward gear g at [g - 1], R at the last
     * slot): speeds x curvatures points (0: none for this gear), the axes, and the correction
     * row by row (speed-major) */
    int slip_speeds[HSTV_SLIP_MAPS], slip_curvatures[HSTV_SLIP_MAPS];
    double slip_speed_m_s[HSTV_SLIP_MAPS * HSTV_SLIP_MAP_MAX_POINTS];
    double slip_curvature_1_m[HSTV_SLIP_MAPS * HSTV_SLIP_MAP_MAX_POINTS];
    double slip_map[HSTV_SLIP_MAPS * HSTV_SLIP_MAP_MAX_POINTS * HSTV_SLIP_MAP_MAX_POINTS];
} hstv_calibration_t;

typedef struct {
    /* law (control/laws.py SteeringLaw) */
    int law; /* enum hstv_law */
    double alpha_max_deg, dead_zone_deg, k_max_1_m, centre_to_lock_ratio;
    double lateral_accel_max_m_s2, hard_link_h_at_lock;
    /* speed_loop (SpeedDifferenceLoop) */
    double proportional_gain, integral_gain_1_s, integral_limit, h_rate_limit_per_s;
    double min_engine_rad_s;
    /* pivot, emergency */
    double pivot_speed_limit_m_s, pivot_yaw_rate_max_rad_s, emergency_h_at_lock;
    /* faults (FaultDetection) */
    double wheel_speed_max_rad_s, engine_speed_max_rad_s, engine_speed_min_rad_s;
    int debounce_ticks;
    double stuck_time_s, stuck_other_change_rad_s, implausible_margin, implausible_offset_rad_s;
    double implausible_time_s, recovery_time_s;
    /* feedback (CurvatureFeedback) */
    int feedback_enabled;
    double fb_integral_gain_1_s, fb_min_speed_m_s, fb_min_curvature_1_m;
    double fb_adapt_tracking_tolerance, fb_correction_min, fb_correction_max;
    /* anti_stall (AntiStall) */
    double stopped_below_rad_s, full_authority_rad_s;
} hstv_config_t;

typedef struct {
    double steering_angle_deg; /* + = left */
    int turn_in_place;         /* 0 / 1 */
    int gear;                  /* -1 R, 0 N, 1 .. n */
    double accelerator;
    double wheel_left_rad_s, wheel_right_rad_s, engine_rad_s, yaw_rate_rad_s;
    unsigned sensor_ok; /* HSTV_OK_* bits */
} hstv_measurements_t;

typedef struct {
    double pump_h;
    int gearbox_brake;
    int mode;  /* enum hstv_mode */
    int fault; /* enum hstv_fault */
    double curvature_req_1_m;
} hstv_command_t;

typedef struct {
    double value, since_s, other_at_change;
} hstv_stuck_t;

typedef struct {
    hstv_calibration_t cal;
    hstv_config_t cfg;
    unsigned long long ticks; /* t = ticks * HSTV_TASK_PERIOD_S, as in Python; 64-bit: no wrap */
    /* fault monitor */
    int pending_fault, pending_ticks; /* pending_ticks saturates at the debounce count */
    hstv_stuck_t stuck[2];
    int implausible_active;
    double implausible_since_s, last_fault_s;
    int any_fault_yet;
    /* loop */
    int mode, fault;
    double h, integral_rad_s, correction, pivot_correction;
    /* the last step's internals (Controller.diagnostics): k_cmd / k_req (the slip map's x
     * the feedback's correction), the required and measured drive-wheel speed difference;
     * for XCP also the curvatures and the PI loop's proportional term */
    double factor, dw_req_rad_s, dw_meas_rad_s;
    double k_req_1_m, k_cmd_1_m, p_term_rad_s;
} hstv_controller_t;

/* Whether the calibration and config describe a core that runs within its arrays (gear
 * count, law, slip-map point counts): for what writes them at run time (XCP, an FMU's
 * parameters); hstv_controller_init trusts its arguments. */
int hstv_config_valid(const hstv_calibration_t *cal, const hstv_config_t *cfg);
void hstv_controller_init(hstv_controller_t *c, const hstv_calibration_t *cal,
                          const hstv_config_t *cfg);
void hstv_controller_reset(hstv_controller_t *c);
hstv_command_t hstv_controller_step(hstv_controller_t *c, const hstv_measurements_t *m);

#endif
